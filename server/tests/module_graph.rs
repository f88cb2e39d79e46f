//! The library's modules import each other without cycles: between the top-level modules
//! (`api`, `app`, `fleet`, …) and between the submodules of every module directory
//! (`fleet/runs.rs`, `fleet/persist.rs`, …).
//!
//! The graph is read from the source: every `use crate::…`, `use super::…` and inline
//! `crate::…` / `super::…` path of the library's code, test modules (`#[cfg(test)]`) left
//! out, each path resolved to the module that defines the item (following a parent's
//! `pub use child::Item` re-exports). The binary's side (`main.rs`, `cli/`) sits above the
//! library and is not part of it.
//!
//! The same reading checks that the domain core (the fleet's state, tick stages and life
//! cycle, tasks, planning, control, safety, maps) reaches, through everything it imports, no
//! async runtime, web stack, database or OpenCV.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type ModPath = Vec<String>;

/// One source file of the library.
struct Source {
    module: ModPath,
    text: String,
    file: PathBuf,
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .expect("read src dir")
        .map(|e| e.expect("dir entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

fn module_of(src: &Path, file: &Path) -> ModPath {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
        parts.pop();
    }
    parts
}

/// The text without comments.
fn strip_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let bytes = text.as_bytes();
    let mut i = 0;
    let mut in_string = false;
    while i < bytes.len() {
        let c = bytes[i];
        if in_string {
            out.push(c as char);
            if c == b'\\' && i + 1 < bytes.len() {
                out.push(bytes[i + 1] as char);
                i += 2;
                continue;
            }
            if c == b'"' {
                in_string = false;
            }
            i += 1;
        } else if c == b'"' {
            in_string = true;
            out.push('"');
            i += 1;
        } else if c == b'/' && bytes.get(i + 1) == Some(&b'/') {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
        } else if c == b'/' && bytes.get(i + 1) == Some(&b'*') {
            let end = text[i + 2..]
                .find("*/")
                .map_or(bytes.len(), |e| i + 2 + e + 2);
            i = end;
        } else {
            // Keep non-ASCII text intact (it only matters that paths survive).
            let ch = text[i..].chars().next().expect("char");
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// The text without the items marked `#[cfg(test)]` (test modules, test-only imports).
fn strip_test_items(text: &str) -> String {
    let mut text = text.to_string();
    while let Some(at) = text.find("#[cfg(test)]") {
        let rest = &text[at..];
        let semi = rest.find(';');
        let brace = rest.find('{');
        let end = match (semi, brace) {
            (Some(s), Some(b)) if s < b => at + s + 1,
            (Some(s), None) => at + s + 1,
            (_, Some(b)) => {
                let mut depth = 0usize;
                let mut end = text.len();
                for (k, ch) in text[at + b..].char_indices() {
                    match ch {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = at + b + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            (None, None) => text.len(),
        };
        text.replace_range(at..end, "");
    }
    text
}

/// Modules declared `#[cfg(test)] mod name;` in `text` (files that only tests compile).
fn test_only_children(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("#[cfg(test)]") {
        let after = rest[at + "#[cfg(test)]".len()..].trim_start();
        if let Some(decl) = after.strip_prefix("mod ") {
            let name: String = decl
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if decl[name.len()..].trim_start().starts_with(';') {
                out.push(name);
            }
        }
        rest = &rest[at + 1..];
    }
    out
}

/// Expands a `use` tree (`a::{b, c::{d, e}}`) into its paths.
fn expand_use_tree(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        let path = tree.split(" as ").next().unwrap_or("").trim();
        return vec![path.to_string()];
    };
    let prefix = tree[..open].trim_end_matches("::").trim();
    let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let mut parts = Vec::new();
    let mut depth = 0usize;
    let mut start = 0;
    for (k, ch) in inner.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => depth = depth.saturating_sub(1),
            ',' if depth == 0 => {
                parts.push(&inner[start..k]);
                start = k + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    let mut out = Vec::new();
    for part in parts.iter().map(|p| p.trim()).filter(|p| !p.is_empty()) {
        for sub in expand_use_tree(part) {
            if sub == "self" {
                out.push(prefix.to_string());
            } else if prefix.is_empty() {
                out.push(sub);
            } else {
                out.push(format!("{prefix}::{sub}"));
            }
        }
    }
    out
}

/// Every path of `text` that starts at `crate`, `super` or `self`, as written.
fn paths_in(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    // `use` statements, braces expanded.
    let mut rest = text;
    while let Some(at) = find_word(rest, "use") {
        let stmt_start = at + 3;
        let Some(len) = rest[stmt_start..].find(';') else {
            break;
        };
        out.extend(expand_use_tree(&rest[stmt_start..stmt_start + len]));
        rest = &rest[stmt_start + len..];
    }
    // Inline paths.
    for root in ["crate::", "super::"] {
        let mut rest = text;
        while let Some(at) = rest.find(root) {
            let boundary = rest[..at]
                .chars()
                .next_back()
                .is_none_or(|c| !(c.is_alphanumeric() || c == '_' || c == ':'));
            let path: String = rest[at..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            if boundary {
                out.push(path.trim_end_matches(':').to_string());
            }
            rest = &rest[at + root.len()..];
        }
    }
    out
}

/// Where `word` stands alone (not inside an identifier).
fn find_word(text: &str, word: &str) -> Option<usize> {
    let mut from = 0;
    while let Some(k) = text[from..].find(word) {
        let at = from + k;
        let before = text[..at]
            .chars()
            .next_back()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        let after = text[at + word.len()..]
            .chars()
            .next()
            .is_some_and(|c| c.is_whitespace());
        if before && after {
            return Some(at);
        }
        from = at + word.len();
    }
    None
}

/// The absolute segments of `path` as written in `module`.
fn absolute(path: &str, module: &ModPath) -> Option<ModPath> {
    let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let (mut base, rest) = match *segs.first()? {
        "crate" => (Vec::new(), &segs[1..]),
        "self" => (module.clone(), &segs[1..]),
        "super" => {
            let mut base = module.clone();
            let mut k = 0;
            while segs.get(k) == Some(&"super") {
                base.pop()?;
                k += 1;
            }
            (base, &segs[k..])
        }
        _ => return None,
    };
    base.extend(rest.iter().map(|s| s.to_string()));
    Some(base)
}

struct Library {
    modules: BTreeSet<ModPath>,
    /// Per module: item name → the child module it is re-exported from.
    reexports: BTreeMap<ModPath, BTreeMap<String, String>>,
    sources: Vec<Source>,
}

fn load() -> Library {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut sources: Vec<Source> = files
        .iter()
        .map(|f| Source {
            module: module_of(&src, f),
            text: std::fs::read_to_string(f).expect("read source"),
            file: f.clone(),
        })
        .filter(|s| !s.module.first().is_some_and(|m| m == "main" || m == "cli"))
        .collect();
    // Files only tests compile, and everything below them.
    let mut test_only: Vec<ModPath> = Vec::new();
    for s in &sources {
        for child in test_only_children(&s.text) {
            let mut m = s.module.clone();
            m.push(child);
            test_only.push(m);
        }
    }
    sources.retain(|s| !test_only.iter().any(|t| s.module.starts_with(t)));
    for s in &mut sources {
        s.text = strip_test_items(&strip_comments(&s.text));
    }
    let modules: BTreeSet<ModPath> = sources.iter().map(|s| s.module.clone()).collect();
    let mut reexports: BTreeMap<ModPath, BTreeMap<String, String>> = BTreeMap::new();
    for s in &sources {
        let mut rest = s.text.as_str();
        while let Some(at) = rest.find("pub use ") {
            let start = at + "pub use ".len();
            let Some(len) = rest[start..].find(';') else {
                break;
            };
            for path in expand_use_tree(&rest[start..start + len]) {
                let segs: Vec<&str> = path.split("::").collect();
                let Some(first) = segs.first() else { continue };
                let first = if *first == "self" {
                    segs.get(1).copied().unwrap_or("")
                } else {
                    first
                };
                let mut child = s.module.clone();
                child.push(first.to_string());
                if modules.contains(&child)
                    && let Some(item) = segs.last()
                {
                    reexports
                        .entry(s.module.clone())
                        .or_default()
                        .insert(item.to_string(), first.to_string());
                }
            }
            rest = &rest[start + len..];
        }
    }
    Library {
        modules,
        reexports,
        sources,
    }
}

impl Library {
    /// The module that defines what `segments` names: the longest module prefix, then down
    /// through re-exports.
    fn resolve(&self, segments: &[String]) -> ModPath {
        let mut module: ModPath = Vec::new();
        for (k, seg) in segments.iter().enumerate() {
            let mut next = module.clone();
            next.push(seg.clone());
            if self.modules.contains(&next) {
                module = next;
                continue;
            }
            if k + 1 == segments.len()
                && let Some(child) = self.reexports.get(&module).and_then(|r| r.get(seg))
            {
                module.push(child.clone());
            }
            break;
        }
        module
    }

    /// Edges between the children of `parent` (`[]` = the top-level modules), with one file
    /// that shows each.
    fn graph(&self, parent: &ModPath) -> BTreeMap<(String, String), String> {
        let depth = parent.len();
        let mut edges = BTreeMap::new();
        for s in &self.sources {
            if s.module.len() <= depth || !s.module.starts_with(parent) {
                continue;
            }
            for path in paths_in(&s.text) {
                let Some(abs) = absolute(&path, &s.module) else {
                    continue;
                };
                let target = self.resolve(&abs);
                if target.len() <= depth || !target.starts_with(parent) {
                    continue;
                }
                let (from, to) = (&s.module[depth], &target[depth]);
                if from != to {
                    edges
                        .entry((from.clone(), to.clone()))
                        .or_insert_with(|| format!("{} uses {path}", s.file.display()));
                }
            }
        }
        edges
    }
}

/// A cycle of `edges`, if there is one (as the modules along it, first repeated last).
fn find_cycle(edges: &BTreeMap<(String, String), String>) -> Option<Vec<String>> {
    let mut next: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (from, to) in edges.keys() {
        next.entry(from).or_default().push(to);
    }
    fn visit<'a>(
        node: &'a str,
        next: &BTreeMap<&'a str, Vec<&'a str>>,
        state: &mut BTreeMap<&'a str, u8>,
        stack: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        state.insert(node, 1);
        stack.push(node);
        for &to in next.get(node).into_iter().flatten() {
            match state.get(to) {
                Some(1) => {
                    let from = stack.iter().position(|n| *n == to).unwrap_or(0);
                    let mut cycle: Vec<String> =
                        stack[from..].iter().map(|s| s.to_string()).collect();
                    cycle.push(to.to_string());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(to, next, state, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        state.insert(node, 2);
        None
    }
    let mut state = BTreeMap::new();
    let nodes: Vec<&str> = next.keys().copied().collect();
    for n in nodes {
        if !state.contains_key(n) {
            let mut stack = Vec::new();
            if let Some(c) = visit(n, &next, &mut state, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

fn explain(cycle: &[String], edges: &BTreeMap<(String, String), String>) -> String {
    cycle
        .windows(2)
        .map(|w| {
            let why = edges
                .get(&(w[0].clone(), w[1].clone()))
                .map_or("", String::as_str);
            format!("  {} → {}: {why}", w[0], w[1])
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn top_level_modules_import_each_other_without_cycles() {
    let lib = load();
    let edges = lib.graph(&Vec::new());
    // The reading works: the known layering shows up.
    assert!(
        edges.contains_key(&("api".into(), "app".into())),
        "api → app not found"
    );
    assert!(
        edges.contains_key(&("app".into(), "fleet".into())),
        "app → fleet not found"
    );
    if let Some(cycle) = find_cycle(&edges) {
        panic!(
            "import cycle between top-level modules:\n{}",
            explain(&cycle, &edges)
        );
    }
}

#[test]
fn submodules_of_every_module_import_each_other_without_cycles() {
    let lib = load();
    let fleet = lib.graph(&vec!["fleet".to_string()]);
    assert!(
        fleet.contains_key(&("tasks".into(), "runtime".into())),
        "fleet: tasks → runtime not found"
    );
    let mut cycles = Vec::new();
    for parent in &lib.modules {
        let edges = lib.graph(parent);
        if let Some(cycle) = find_cycle(&edges) {
            cycles.push(format!(
                "in {}:\n{}",
                parent.join("::"),
                explain(&cycle, &edges)
            ));
        }
    }
    assert!(cycles.is_empty(), "import cycles:\n{}", cycles.join("\n"));
}

#[test]
fn use_trees_expand_and_paths_resolve() {
    assert_eq!(
        expand_use_tree("crate::fleet::{self, persist::{Persist, grid_of}, runs::RunSink as Sink}"),
        [
            "crate::fleet",
            "crate::fleet::persist::Persist",
            "crate::fleet::persist::grid_of",
            "crate::fleet::runs::RunSink",
        ]
    );
    let m: ModPath = vec!["vision".into(), "capture".into()];
    assert_eq!(
        absolute("super::tracker::Tracker", &m),
        Some(vec!["vision".into(), "tracker".into(), "Tracker".into()])
    );
    assert_eq!(
        absolute("super::super::pose::Pose", &m),
        Some(vec!["pose".into(), "Pose".into()])
    );
    let stripped = strip_test_items(
        "use crate::a::X;\n#[cfg(test)]\nmod tests {\n use crate::b::Y; fn f() { {} }\n}\nuse crate::c::Z;",
    );
    assert!(!stripped.contains("crate::b"), "{stripped}");
    assert!(stripped.contains("crate::c::Z"), "{stripped}");
    assert!(!strip_comments("x // crate::a::B\n/* crate::c */ y").contains("crate"));
}

/// The crates a pure module may not reach: the async runtime, the web stack, the database
/// and OpenCV.
const IO_CRATES: [&str; 6] = ["tokio", "axum", "tower", "hyper", "rusqlite", "opencv"];

/// The first I/O crate `text` names (`tokio::…`, …), if any.
fn io_crate_in(text: &str) -> Option<&'static str> {
    IO_CRATES.into_iter().find(|krate| {
        let needle = format!("{krate}::");
        text.match_indices(&needle).any(|(at, _)| {
            text[..at]
                .chars()
                .next_back()
                .is_none_or(|c| !(c.is_alphanumeric() || c == '_' || c == ':'))
        })
    })
}

impl Library {
    /// The modules `root` imports, directly or through others (itself included), each with
    /// the file that first brought it in.
    fn reach(&self, root: &ModPath) -> BTreeMap<ModPath, String> {
        let mut seen: BTreeMap<ModPath, String> = BTreeMap::new();
        seen.insert(root.clone(), root.join("::"));
        let mut todo = vec![root.clone()];
        while let Some(m) = todo.pop() {
            for s in self.sources.iter().filter(|s| s.module.starts_with(&m)) {
                for path in paths_in(&s.text) {
                    let Some(abs) = absolute(&path, &s.module) else {
                        continue;
                    };
                    let target = self.resolve(&abs);
                    if target.is_empty() || seen.keys().any(|k| target.starts_with(k)) {
                        continue;
                    }
                    seen.insert(target.clone(), format!("{} uses {path}", s.file.display()));
                    todo.push(target);
                }
            }
        }
        seen
    }
}

#[test]
fn the_domain_core_reaches_no_async_runtime_web_stack_database_or_opencv() {
    let lib = load();
    let core = [
        "fleet::state",
        "fleet::tick",
        "fleet::lifecycle",
        "fleet::guard",
        "fleet::status",
        "fleet::routing",
        "fleet::watchdog",
        "fleet::law",
        "task",
        "plan",
        "control",
        "safety",
        "map",
        "pose",
        "clock",
        "paging",
    ];
    // The reading works: a module known to use tokio is caught.
    let runtime: ModPath = vec!["fleet".into(), "runtime".into()];
    assert!(
        lib.sources
            .iter()
            .filter(|s| s.module == runtime)
            .any(|s| io_crate_in(&s.text) == Some("tokio")),
        "fleet::runtime's tokio not found"
    );
    let mut found = Vec::new();
    for name in core {
        let root: ModPath = name.split("::").map(String::from).collect();
        assert!(lib.modules.contains(&root), "no module {name}");
        for (module, why) in lib.reach(&root) {
            for s in lib.sources.iter().filter(|s| s.module == module) {
                if let Some(krate) = io_crate_in(&s.text) {
                    found.push(format!(
                        "{name} reaches {} ({why}), which uses {krate}",
                        s.file.display()
                    ));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "the domain core does I/O:\n{}",
        found.join("\n")
    );
}
