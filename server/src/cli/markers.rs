//! `convoy markers`: printable ArUco marker sheets at an exact physical size.
//!
//! `convoy markers --dictionary DICT_4X4_50 --ids 1-4 --side-mm 100 --out markers.pdf` writes
//! a PDF whose markers measure `--side-mm` on paper when printed at 100 % ("actual size"),
//! each with a quiet zone, cut marks and a label; `--png FILE` (or `--out FILE.png`) also
//! writes the first page as an image at `--dpi`.

use anyhow::{Context, bail};
use convoy::vision::sheet::{self, Paper, SheetSpec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Paper sizes on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum PaperArg {
    /// ISO A4 (210 × 297 mm).
    A4,
    /// US Letter (8.5 × 11 in).
    Letter,
}

/// Arguments of `convoy markers`.
#[derive(clap::Args)]
pub struct Args {
    /// ArUco dictionary, by its OpenCV name (DICT_4X4_50, DICT_5X5_100, DICT_6X6_250,
    /// DICT_ARUCO_ORIGINAL...).
    #[arg(long, default_value = "DICT_4X4_50")]
    dictionary: String,
    /// Marker ids: ids and ranges separated by commas, e.g. `1-4` or `0,2,5-7`.
    #[arg(long, default_value = "1-4")]
    ids: String,
    /// Side of each marker's black square on paper, millimetres.
    #[arg(long, default_value_t = 100.0)]
    side_mm: f64,
    /// Output file: `.pdf` (exact scale) or `.png` (first page at --dpi).
    #[arg(long)]
    out: PathBuf,
    /// Also write the first page as a PNG image.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Resolution of PNG output, dots per inch.
    #[arg(long, default_value_t = 300.0)]
    dpi: f64,
    /// Paper size.
    #[arg(long, value_enum, default_value_t = PaperArg::A4)]
    paper: PaperArg,
    /// Page margin, millimetres.
    #[arg(long, default_value_t = 10.0)]
    margin_mm: f64,
}

/// Parses `1-4,7,9-10` into ids (in order, duplicates refused).
pub fn parse_ids(text: &str) -> anyhow::Result<Vec<u32>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (first, last) = match part.split_once('-') {
            Some((a, b)) => (a.trim().parse::<u32>(), b.trim().parse::<u32>()),
            None => (part.parse::<u32>(), part.parse::<u32>()),
        };
        let (Ok(first), Ok(last)) = (first, last) else {
            bail!("--ids: {part:?} is not an id or a range like 1-4");
        };
        if first > last || last - first > 10_000 {
            bail!("--ids: bad range {part:?}");
        }
        for id in first..=last {
            if ids.contains(&id) {
                bail!("--ids: id {id} appears twice");
            }
            ids.push(id);
        }
    }
    if ids.is_empty() {
        bail!("--ids: no marker ids");
    }
    Ok(ids)
}

/// Writes the first page of `spec` as a PNG.
fn write_png(spec: &SheetSpec, dpi: f64, path: &Path) -> anyhow::Result<()> {
    let frame = sheet::render_png_page(spec, dpi)?;
    frame
        .write(path)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "wrote {} ({}×{} px at {dpi} dpi; a marker is {:.1} px)",
        path.display(),
        frame.width(),
        frame.height(),
        spec.side_mm / 25.4 * dpi
    );
    Ok(())
}

/// Runs `convoy markers`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let Some(dictionary) = sheet::dictionary_from_name(&args.dictionary) else {
        let names: Vec<String> = sheet::DICTIONARIES
            .into_iter()
            .map(sheet::dictionary_name)
            .collect();
        bail!(
            "--dictionary: unknown {:?}; one of {}",
            args.dictionary,
            names.join(", ")
        );
    };
    let spec = SheetSpec {
        dictionary,
        ids: parse_ids(&args.ids)?,
        side_mm: args.side_mm,
        paper: match args.paper {
            PaperArg::A4 => Paper::A4,
            PaperArg::Letter => Paper::Letter,
        },
        margin_mm: args.margin_mm,
    };
    let is_png = args
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        write_png(&spec, args.dpi, &args.out)?;
    } else {
        let pdf = sheet::write_pdf(&spec)?;
        std::fs::write(&args.out, pdf)
            .with_context(|| format!("writing {}", args.out.display()))?;
        let pages = spec.layout()?.last().map_or(1, |p| p.page + 1);
        println!(
            "wrote {} ({} markers of {} mm, {pages} page(s)); print at 100 % (actual size)",
            args.out.display(),
            spec.ids.len(),
            spec.side_mm
        );
    }
    if let Some(png) = &args.png {
        write_png(&spec, args.dpi, png)?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_and_ranges_parse() {
        assert_eq!(parse_ids("1-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_ids("0, 2,5-6").unwrap(), vec![0, 2, 5, 6]);
        assert!(parse_ids("4-1").is_err());
        assert!(parse_ids("1,1").is_err());
        assert!(parse_ids("x").is_err());
        assert!(parse_ids("").is_err());
    }
}
