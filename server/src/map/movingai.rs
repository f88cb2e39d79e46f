//! MovingAI benchmark formats: `.map` grids and `.scen` scenario files.
//!
//! A `.map` file is four header lines — `type <name>`, `height H`, `width W` (these two in
//! either order), `map` — followed by exactly H rows of exactly W characters. `.`, `G` and
//! `S` are free; `@`, `O`, `T` and `W` are blocked. `x` is the column and `y` the row, origin
//! top-left, as in [`Cell`]. Any other character, a short or long row, a missing or extra
//! row, or a bad header is a [`MapError::Syntax`] naming the 1-based line and column.
//! [`write_map`] writes the canonical form (`type octile`, `.` free, `@` blocked), so
//! `write_map(&parse_map(text)?)` reproduces every canonical file byte for byte.
//!
//! A `.scen` file is the line `version 1` (or `version 1.0`) followed by one query per line:
//! nine tab-separated fields `bucket map width height start_x start_y goal_x goal_y
//! optimal_length`.

use crate::map::error::MapError;
use crate::map::grid::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Whether a `.map` character is free (`Some(false)`), blocked (`Some(true)`) or invalid.
fn blocked_of_char(c: char) -> Option<bool> {
    match c {
        '.' | 'G' | 'S' => Some(false),
        '@' | 'O' | 'T' | 'W' => Some(true),
        _ => None,
    }
}

/// Lines of `text` with a trailing `\r` removed (CRLF files are accepted).
fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l))
}

/// Parses `key value` on a header line; the error names the line and column.
fn header_value<'a>(line_no: usize, line: Option<&'a str>, key: &str) -> Result<&'a str, MapError> {
    let Some(line) = line else {
        return Err(MapError::syntax(
            line_no,
            1,
            format!("missing header line `{key} ...`"),
        ));
    };
    let Some(rest) = line.strip_prefix(key) else {
        return Err(MapError::syntax(
            line_no,
            1,
            format!("expected `{key} ...`, found `{line}`"),
        ));
    };
    let value = rest.trim_start_matches(' ');
    if value.len() == rest.len() || value.is_empty() {
        return Err(MapError::syntax(
            line_no,
            key.len() + 1,
            format!("expected a value after `{key} `"),
        ));
    }
    Ok(value)
}

/// Parses a positive dimension `height N` / `width N`.
fn parse_dimension(line_no: usize, line: &str, key: &str) -> Result<u32, MapError> {
    let value = header_value(line_no, Some(line), key)?;
    let column = line.len() - value.len() + 1;
    match value.parse::<u32>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(MapError::syntax(
            line_no,
            column,
            format!("`{value}` is not a positive {key}"),
        )),
    }
}

/// Parses a MovingAI `.map` text into a grid called `name` (default cell size and origin).
pub fn parse_map(text: &str, name: &str) -> Result<Grid, MapError> {
    let mut it = lines(text);
    let (l1, type_line) = it.next().unwrap_or((1, ""));
    header_value(l1, Some(type_line), "type")?;
    let mut height = None;
    let mut width = None;
    for _ in 0..2 {
        let (n, line) = it.next().unwrap_or((l1 + 1, ""));
        if line.starts_with("height") && height.is_none() {
            height = Some(parse_dimension(n, line, "height")?);
        } else if line.starts_with("width") && width.is_none() {
            width = Some(parse_dimension(n, line, "width")?);
        } else {
            let want = if height.is_none() { "height" } else { "width" };
            return Err(MapError::syntax(
                n,
                1,
                format!("expected `{want} N`, found `{line}`"),
            ));
        }
    }
    let (height, width) = match (height, width) {
        (Some(h), Some(w)) => (h, w),
        _ => return Err(MapError::syntax(l1, 1, "header lacks height or width")),
    };
    let (map_no, map_line) = it.next().unwrap_or((l1 + 3, ""));
    if map_line != "map" {
        return Err(MapError::syntax(
            map_no,
            1,
            format!("expected `map`, found `{map_line}`"),
        ));
    }
    // Rows are validated before the grid is allocated, so a header declaring a huge map
    // over a short file is an error, not a huge allocation.
    let mut blocked: Vec<bool> = Vec::new();
    let mut rows = 0u32;
    let mut last_line = map_no;
    for (n, line) in it {
        last_line = n;
        if rows == height {
            if line.trim().is_empty() {
                continue;
            }
            return Err(MapError::syntax(
                n,
                1,
                format!("extra row after the {height} rows the header declares"),
            ));
        }
        let mut count = 0u32;
        for (col, c) in line.chars().enumerate() {
            if count == width {
                return Err(MapError::syntax(
                    n,
                    col + 1,
                    format!("row is longer than the declared width {width}"),
                ));
            }
            let Some(b) = blocked_of_char(c) else {
                return Err(MapError::syntax(
                    n,
                    col + 1,
                    format!("invalid map character {c:?} (free: . G S, blocked: @ O T W)"),
                ));
            };
            blocked.push(b);
            count += 1;
        }
        if count < width {
            return Err(MapError::syntax(
                n,
                count as usize + 1,
                format!("row has {count} characters, expected {width}"),
            ));
        }
        rows += 1;
    }
    if rows < height {
        return Err(MapError::syntax(
            last_line,
            1,
            format!("map has {rows} rows, the header declares {height}"),
        ));
    }
    let mut grid = Grid::new(name, width, height)?;
    for (i, _) in blocked.iter().enumerate().filter(|(_, b)| **b) {
        let cell = grid.cell_of_index(i);
        grid.set_blocked(cell, true)?;
    }
    Ok(grid)
}

/// Writes a grid as a canonical MovingAI `.map` text (`type octile`, `.` free, `@` blocked,
/// `\n` line ends).
pub fn write_map(grid: &Grid) -> String {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let mut out = String::with_capacity(40 + (w + 1) * h);
    let _ = write!(out, "type octile\nheight {h}\nwidth {w}\nmap\n");
    for row in grid.blocked_cells().chunks(w) {
        out.extend(row.iter().map(|&b| if b { '@' } else { '.' }));
        out.push('\n');
    }
    out
}

/// One query of a `.scen` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioQuery {
    /// The benchmark bucket (field 1).
    pub bucket: u32,
    /// The map file the query was made for (field 2).
    pub map: String,
    /// Map width in cells (field 3).
    pub map_width: u32,
    /// Map height in cells (field 4).
    pub map_height: u32,
    /// Start cell (fields 5, 6).
    pub start: Cell,
    /// Goal cell (fields 7, 8).
    pub goal: Cell,
    /// The file's optimal path length (field 9; MovingAI's own cost model).
    pub optimal_length: f64,
    /// 1-based line number of the query in its file (0 when not read from a file).
    #[serde(default)]
    pub line: usize,
}

/// Parses a MovingAI `.scen` text (`version 1`, then 9 tab-separated fields per line).
/// Blank lines are skipped. Errors name the line and the column where the bad field starts.
pub fn parse_scen(text: &str) -> Result<Vec<ScenarioQuery>, MapError> {
    let mut it = lines(text);
    let (n, first) = it.next().unwrap_or((1, ""));
    let version = first.trim_end();
    if version != "version 1" && version != "version 1.0" {
        return Err(MapError::syntax(
            n,
            1,
            format!("expected `version 1`, found `{version}`"),
        ));
    }
    let mut out = Vec::new();
    for (n, line) in it {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split('\t').collect();
        if fields.len() != 9 {
            return Err(MapError::syntax(
                n,
                1,
                format!("expected 9 tab-separated fields, found {}", fields.len()),
            ));
        }
        let mut columns = [0usize; 9];
        let mut col = 1;
        for (i, f) in fields.iter().enumerate() {
            columns[i] = col;
            col += f.chars().count() + 1;
        }
        let int = |i: usize, what: &str| -> Result<u32, MapError> {
            fields[i].trim().parse::<u32>().map_err(|_| {
                MapError::syntax(
                    n,
                    columns[i],
                    format!("{what} `{}` is not a non-negative integer", fields[i]),
                )
            })
        };
        let bucket = int(0, "bucket")?;
        let map_width = int(2, "map width")?;
        let map_height = int(3, "map height")?;
        let start = Cell::new(int(4, "start x")?, int(5, "start y")?);
        let goal = Cell::new(int(6, "goal x")?, int(7, "goal y")?);
        let optimal_length = match fields[8].trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => {
                return Err(MapError::syntax(
                    n,
                    columns[8],
                    format!(
                        "optimal length `{}` is not a non-negative number",
                        fields[8]
                    ),
                ));
            }
        };
        out.push(ScenarioQuery {
            bucket,
            map: fields[1].to_string(),
            map_width,
            map_height,
            start,
            goal,
            optimal_length,
            line: n,
        });
    }
    Ok(out)
}

/// Writes queries as a `.scen` text (`version 1`, 9 tab-separated fields, 8 decimals for
/// the optimal length as MovingAI files do).
pub fn write_scen(queries: &[ScenarioQuery]) -> String {
    let mut out = String::from("version 1\n");
    for q in queries {
        let _ = writeln!(
            out,
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.8}",
            q.bucket,
            q.map,
            q.map_width,
            q.map_height,
            q.start.x,
            q.start.y,
            q.goal.x,
            q.goal.y,
            q.optimal_length
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "type octile\nheight 3\nwidth 4\nmap\n.@..\n..T.\nGS.W\n";

    fn syntax_at(err: MapError) -> (usize, usize) {
        match err {
            MapError::Syntax { line, column, .. } => (line, column),
            other => panic!("expected a syntax error, got {other}"),
        }
    }

    #[test]
    fn parses_a_valid_map() {
        let g = parse_map(SMALL, "small").unwrap();
        assert_eq!((g.width(), g.height()), (4, 3));
        assert_eq!(g.name(), "small");
        assert!(g.is_blocked(Cell::new(1, 0)));
        assert!(g.is_blocked(Cell::new(2, 1)));
        assert!(g.is_blocked(Cell::new(3, 2)));
        assert!(g.is_free(Cell::new(0, 2)) && g.is_free(Cell::new(1, 2)));
        assert_eq!(g.blocked_count(), 3);
    }

    #[test]
    fn width_before_height_and_crlf_are_accepted() {
        let text = "type octile\r\nwidth 2\r\nheight 1\r\nmap\r\n.@\r\n";
        let g = parse_map(text, "t").unwrap();
        assert_eq!((g.width(), g.height()), (2, 1));
        assert!(g.is_blocked(Cell::new(1, 0)));
    }

    #[test]
    fn canonical_text_round_trips_byte_for_byte() {
        let canonical = "type octile\nheight 3\nwidth 4\nmap\n.@..\n..@.\n...@\n";
        let g = parse_map(canonical, "t").unwrap();
        assert_eq!(write_map(&g), canonical);
        // Non-canonical characters normalise to `.`/`@` and the grid survives.
        let g2 = parse_map(SMALL, "small").unwrap();
        assert_eq!(parse_map(&write_map(&g2), "small").unwrap(), g2);
    }

    #[test]
    fn invalid_maps_name_line_and_column() {
        let bad_char = "type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n";
        assert_eq!(syntax_at(parse_map(bad_char, "t").unwrap_err()), (6, 2));
        let short = "type octile\nheight 2\nwidth 3\nmap\n...\n..\n";
        assert_eq!(syntax_at(parse_map(short, "t").unwrap_err()), (6, 3));
        let long = "type octile\nheight 2\nwidth 3\nmap\n....\n...\n";
        assert_eq!(syntax_at(parse_map(long, "t").unwrap_err()), (5, 4));
        let missing_row = "type octile\nheight 3\nwidth 3\nmap\n...\n...\n";
        assert_eq!(syntax_at(parse_map(missing_row, "t").unwrap_err()).0, 7);
        let extra_row = "type octile\nheight 1\nwidth 3\nmap\n...\n...\n";
        assert_eq!(syntax_at(parse_map(extra_row, "t").unwrap_err()), (6, 1));
        let bad_height = "type octile\nheight x\nwidth 3\nmap\n...\n";
        assert_eq!(syntax_at(parse_map(bad_height, "t").unwrap_err()), (2, 8));
        let zero = "type octile\nheight 0\nwidth 3\nmap\n";
        assert_eq!(syntax_at(parse_map(zero, "t").unwrap_err()), (2, 8));
        let no_type = "height 1\nwidth 1\nmap\n.\n";
        assert_eq!(syntax_at(parse_map(no_type, "t").unwrap_err()), (1, 1));
        let no_map = "type octile\nheight 1\nwidth 1\nmop\n.\n";
        assert_eq!(syntax_at(parse_map(no_map, "t").unwrap_err()), (4, 1));
        assert!(parse_map("", "t").is_err());
        let msg = parse_map(bad_char, "t").unwrap_err().to_string();
        assert!(msg.contains("line 6, column 2"), "{msg}");
    }

    #[test]
    fn huge_declared_size_over_a_short_file_is_an_error() {
        let text = "type octile\nheight 65536\nwidth 65536\nmap\n..\n";
        assert_eq!(syntax_at(parse_map(text, "t").unwrap_err()), (5, 3));
    }

    #[test]
    fn scen_parses_and_round_trips() {
        let text = "version 1\n0\tw.map\t161\t63\t1\t2\t30\t40\t57.00000000\n\
                    3\tw.map\t161\t63\t5\t6\t7\t8\t4.41421356\n";
        let qs = parse_scen(text).unwrap();
        assert_eq!(qs.len(), 2);
        assert_eq!(qs[0].start, Cell::new(1, 2));
        assert_eq!(qs[0].goal, Cell::new(30, 40));
        assert_eq!(qs[1].bucket, 3);
        assert_eq!(qs[1].line, 3);
        assert!((qs[1].optimal_length - 4.41421356).abs() < 1e-12);
        assert_eq!(write_scen(&qs), text);
    }

    #[test]
    fn invalid_scen_names_line_and_column() {
        assert_eq!(syntax_at(parse_scen("version 2\n").unwrap_err()), (1, 1));
        let few = "version 1\n0\tm\t1\t1\t0\t0\t0\t0\n";
        assert_eq!(syntax_at(parse_scen(few).unwrap_err()), (2, 1));
        let bad = "version 1\n0\tm\t10\t10\t0\t-1\t0\t0\t1\n";
        assert_eq!(syntax_at(parse_scen(bad).unwrap_err()), (2, 13));
        let bad_len = "version 1\n0\tm\t10\t10\t0\t1\t0\t0\tx\n";
        assert_eq!(syntax_at(parse_scen(bad_len).unwrap_err()), (2, 19));
    }
}
