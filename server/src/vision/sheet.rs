//! Printable marker sheets: ArUco markers at an exact physical size as a PDF (vector modules,
//! so the printed side equals the requested side whatever the printer's resolution) or as a
//! PNG at a given resolution.
//!
//! Each marker is drawn with a one-module white quiet zone inside a square of cut marks, and
//! labelled (PDF) with its dictionary, id and side. The PDF is written here directly (one
//! content stream per page, filled rectangles in points, the standard Helvetica font): no
//! PDF library is needed for rectangles, lines and one line of text per marker.

use std::fmt::Write as _;

use super::aruco::{self, Frame};
use super::error::VisionError;
use super::marker::{Dictionary, PixelRect};

/// PDF points per millimetre (1 pt = 1/72 in).
pub const PT_PER_MM: f64 = 72.0 / 25.4;

/// Every dictionary the detector supports, in the order of [`Dictionary`].
pub const DICTIONARIES: [Dictionary; 8] = [
    Dictionary::Dict4x4_50,
    Dictionary::Dict4x4_100,
    Dictionary::Dict4x4_250,
    Dictionary::Dict5x5_50,
    Dictionary::Dict5x5_100,
    Dictionary::Dict6x6_50,
    Dictionary::Dict6x6_250,
    Dictionary::ArucoOriginal,
];

/// The OpenCV name of a dictionary (`DICT_4X4_50`...), as in the config file.
pub fn dictionary_name(dictionary: Dictionary) -> String {
    match serde_json::to_value(dictionary) {
        Ok(serde_json::Value::String(name)) => name,
        _ => format!("{dictionary:?}"),
    }
}

/// The dictionary of an OpenCV name (`DICT_6X6_250`; case-insensitive).
pub fn dictionary_from_name(name: &str) -> Option<Dictionary> {
    DICTIONARIES
        .into_iter()
        .find(|d| dictionary_name(*d).eq_ignore_ascii_case(name))
}

/// Paper sizes, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Paper {
    /// ISO A4, 210 × 297 mm.
    #[default]
    A4,
    /// US Letter, 215.9 × 279.4 mm.
    Letter,
}

impl Paper {
    /// Width and height in millimetres (portrait).
    pub fn size_mm(self) -> (f64, f64) {
        match self {
            Self::A4 => (210.0, 297.0),
            Self::Letter => (215.9, 279.4),
        }
    }
}

/// What to print.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetSpec {
    /// The markers' dictionary.
    pub dictionary: Dictionary,
    /// Marker ids, in print order.
    pub ids: Vec<u32>,
    /// Side of each marker's black square (outer border included), millimetres.
    pub side_mm: f64,
    /// Paper size.
    pub paper: Paper,
    /// Page margin, millimetres.
    pub margin_mm: f64,
}

/// Where one marker goes: page index and the lower-left corner of its black square, in
/// millimetres from the page's lower-left corner (PDF orientation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Marker id.
    pub id: u32,
    /// Page index (0-based).
    pub page: usize,
    /// Left edge of the black square, mm.
    pub x_mm: f64,
    /// Bottom edge of the black square, mm.
    pub y_mm: f64,
}

/// Height reserved under each marker's cut square for its label, millimetres.
const LABEL_MM: f64 = 6.0;
/// Length of a cut mark, millimetres.
const CUT_MARK_MM: f64 = 4.0;

impl SheetSpec {
    /// Side of one bit module, millimetres.
    pub fn module_mm(&self) -> f64 {
        self.side_mm / f64::from(self.dictionary.bits() + 2)
    }

    /// Side of the cut square (the marker and its one-module quiet zone), millimetres.
    pub fn cut_mm(&self) -> f64 {
        self.side_mm + 2.0 * self.module_mm()
    }

    /// Checks ids, sizes, and that one marker fits on the page.
    pub fn validate(&self) -> Result<(), VisionError> {
        let invalid = |message: String| Err(VisionError::InvalidConfig(message));
        if self.ids.is_empty() {
            return invalid("no marker ids".into());
        }
        if let Some(id) = self.ids.iter().find(|id| **id >= self.dictionary.len()) {
            return invalid(format!(
                "marker id {id} is not in {} (0..{})",
                dictionary_name(self.dictionary),
                self.dictionary.len()
            ));
        }
        if !(self.side_mm.is_finite() && self.side_mm > 0.0) {
            return invalid(format!("marker side {} mm must be > 0", self.side_mm));
        }
        let (width, height) = self.paper.size_mm();
        let usable = (width - 2.0 * self.margin_mm).min(height - 2.0 * self.margin_mm);
        if self.margin_mm.is_nan()
            || self.margin_mm < 0.0
            || self.cut_mm() + 2.0 * CUT_MARK_MM + LABEL_MM > usable
        {
            return invalid(format!(
                "a {} mm marker (cut square {:.1} mm) does not fit on {:?} paper with {} mm margins",
                self.side_mm,
                self.cut_mm(),
                self.paper,
                self.margin_mm
            ));
        }
        Ok(())
    }

    /// Lays the markers out in rows and columns, as many per page as fit.
    pub fn layout(&self) -> Result<Vec<Placement>, VisionError> {
        self.validate()?;
        let (width, height) = self.paper.size_mm();
        let pitch_x = self.cut_mm() + 2.0 * CUT_MARK_MM;
        let pitch_y = pitch_x + LABEL_MM;
        let columns = (((width - 2.0 * self.margin_mm) / pitch_x).floor() as usize).max(1);
        let rows = (((height - 2.0 * self.margin_mm) / pitch_y).floor() as usize).max(1);
        let quiet = self.module_mm();
        Ok(self
            .ids
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                let on_page = i % (columns * rows);
                let (row, column) = (on_page / columns, on_page % columns);
                let cut_left = self.margin_mm + CUT_MARK_MM + column as f64 * pitch_x;
                let cut_top = height - self.margin_mm - CUT_MARK_MM - row as f64 * pitch_y;
                Placement {
                    id,
                    page: i / (columns * rows),
                    x_mm: cut_left + quiet,
                    y_mm: cut_top - quiet - self.side_mm,
                }
            })
            .collect())
    }
}

/// The module grid of marker `id`, row 0 at the top: `true` is black. Includes the black
/// border, so it is `(bits + 2)` modules square.
pub fn marker_modules(dictionary: Dictionary, id: u32) -> Result<Vec<Vec<bool>>, VisionError> {
    let image = aruco::render_marker(dictionary, id, 1, 0)?;
    let n = dictionary.bits() + 2;
    (0..n)
        .map(|y| {
            (0..n)
                .map(|x| {
                    image
                        .gray_at(x, y)
                        .map(|gray| gray < 128)
                        .ok_or_else(|| VisionError::BadFrame("marker image too small".into()))
                })
                .collect()
        })
        .collect()
}

/// Formats a length in points with enough digits that rounding stays far below 0.001 mm.
fn pt(mm: f64) -> String {
    format!("{:.4}", mm * PT_PER_MM)
}

/// Escapes a PDF string literal.
fn pdf_string(text: &str) -> String {
    text.chars()
        .filter(|c| c.is_ascii() && !c.is_ascii_control())
        .flat_map(|c| match c {
            '(' | ')' | '\\' => vec!['\\', c],
            _ => vec![c],
        })
        .collect()
}

/// The PDF of the sheet: markers as filled rectangles (runs of black modules), cut marks as
/// 0.2 mm lines at the corners of each cut square, and a label under each.
pub fn write_pdf(spec: &SheetSpec) -> Result<Vec<u8>, VisionError> {
    let placements = spec.layout()?;
    let pages = placements.last().map_or(1, |p| p.page + 1);
    let (width, height) = spec.paper.size_mm();
    let module = spec.module_mm();
    let mut contents = vec![String::new(); pages];
    for placement in &placements {
        let out = &mut contents[placement.page];
        let modules = marker_modules(spec.dictionary, placement.id)?;
        let n = modules.len();
        out.push_str("0 g\n");
        for (row, bits) in modules.iter().enumerate() {
            let y = placement.y_mm + (n - 1 - row) as f64 * module;
            let mut column = 0;
            while column < n {
                if !bits[column] {
                    column += 1;
                    continue;
                }
                let start = column;
                while column < n && bits[column] {
                    column += 1;
                }
                let x = placement.x_mm + start as f64 * module;
                let w = (column - start) as f64 * module;
                let _ = writeln!(out, "{} {} {} {} re f", pt(x), pt(y), pt(w), pt(module));
            }
        }
        // Cut marks: an L outside each corner of the cut square.
        let (left, bottom) = (placement.x_mm - module, placement.y_mm - module);
        let (right, top) = (left + spec.cut_mm(), bottom + spec.cut_mm());
        let _ = writeln!(out, "{} w", pt(0.2));
        for (x, y, dx, dy) in [
            (left, bottom, -1.0, -1.0),
            (right, bottom, 1.0, -1.0),
            (right, top, 1.0, 1.0),
            (left, top, -1.0, 1.0),
        ] {
            let _ = writeln!(
                out,
                "{} {} m {} {} l {} {} m {} {} l S",
                pt(x + dx),
                pt(y),
                pt(x + dx * CUT_MARK_MM),
                pt(y),
                pt(x),
                pt(y + dy),
                pt(x),
                pt(y + dy * CUT_MARK_MM)
            );
        }
        let label = format!(
            "{} id {} - {} mm",
            dictionary_name(spec.dictionary),
            placement.id,
            spec.side_mm
        );
        let _ = writeln!(
            out,
            "BT /F1 8 Tf {} {} Td ({}) Tj ET",
            pt(left),
            pt(bottom - CUT_MARK_MM - 3.5),
            pdf_string(&label)
        );
    }

    // Objects: 1 catalog, 2 page tree, 3 font, then per page: page, contents.
    let kids: Vec<String> = (0..pages).map(|i| format!("{} 0 R", 4 + 2 * i)).collect();
    let mut objects: Vec<String> = vec![
        "<< /Type /Catalog /Pages 2 0 R >>".into(),
        format!(
            "<< /Type /Pages /Kids [{}] /Count {pages} >>",
            kids.join(" ")
        ),
        "<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>".into(),
    ];
    for (i, content) in contents.iter().enumerate() {
        objects.push(format!(
            "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {} {}] /Resources << /Font << /F1 3 0 R >> >> /Contents {} 0 R >>",
            pt(width),
            pt(height),
            5 + 2 * i
        ));
        objects.push(format!(
            "<< /Length {} >>\nstream\n{content}endstream",
            content.len()
        ));
    }
    let mut pdf = String::from("%PDF-1.4\n");
    let mut offsets = Vec::with_capacity(objects.len());
    for (i, object) in objects.iter().enumerate() {
        offsets.push(pdf.len());
        let _ = write!(pdf, "{} 0 obj\n{object}\nendobj\n", i + 1);
    }
    let xref = pdf.len();
    let _ = write!(pdf, "xref\n0 {}\n0000000000 65535 f \n", objects.len() + 1);
    for offset in offsets {
        let _ = writeln!(pdf, "{offset:010} 00000 n ");
    }
    let _ = write!(
        pdf,
        "trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n",
        objects.len() + 1
    );
    Ok(pdf.into_bytes())
}

/// The sheet's first page as a grayscale image at `dpi` dots per inch (markers and cut
/// marks; labels are in the PDF only). A marker's side is `side_mm / 25.4 · dpi` pixels,
/// rounded per module edge.
pub fn render_png_page(spec: &SheetSpec, dpi: f64) -> Result<Frame, VisionError> {
    if !(dpi.is_finite() && (50.0..=1200.0).contains(&dpi)) {
        return Err(VisionError::InvalidConfig(format!(
            "{dpi} dpi: choose 50..=1200"
        )));
    }
    let placements = spec.layout()?;
    let (width, height) = spec.paper.size_mm();
    let px = |mm: f64| (mm / 25.4 * dpi).round() as i64;
    let (width_px, height_px) = (px(width) as u32, px(height) as u32);
    let mut frame = Frame::filled(width_px, height_px, 255)?;
    let module = spec.module_mm();
    // Image rows grow downwards: y_px = height - y_mm.
    let fill = |frame: &mut Frame, x0: f64, y0: f64, x1: f64, y1: f64| {
        let (left, right) = (px(x0), px(x1));
        let (top, bottom) = (px(height - y1), px(height - y0));
        if right > left && bottom > top && left >= 0 && top >= 0 {
            frame.fill_rect(
                PixelRect {
                    x: left as i32,
                    y: top as i32,
                    width: (right - left) as i32,
                    height: (bottom - top) as i32,
                },
                0,
            )
        } else {
            Ok(())
        }
    };
    for placement in placements.iter().filter(|p| p.page == 0) {
        let modules = marker_modules(spec.dictionary, placement.id)?;
        let n = modules.len();
        for (row, bits) in modules.iter().enumerate() {
            for (column, &black) in bits.iter().enumerate() {
                if black {
                    let x = placement.x_mm + column as f64 * module;
                    let y = placement.y_mm + (n - 1 - row) as f64 * module;
                    fill(&mut frame, x, y, x + module, y + module)?;
                }
            }
        }
        let (left, bottom) = (placement.x_mm - module, placement.y_mm - module);
        let (right, top) = (left + spec.cut_mm(), bottom + spec.cut_mm());
        let line = 0.25;
        for (x, y, dx, dy) in [
            (left, bottom, -1.0, -1.0),
            (right, bottom, 1.0, -1.0),
            (right, top, 1.0, 1.0),
            (left, top, -1.0, 1.0),
        ] {
            let (xa, xb) = (x + dx, x + dx * CUT_MARK_MM);
            fill(
                &mut frame,
                xa.min(xb),
                y - line / 2.0,
                xa.max(xb),
                y + line / 2.0,
            )?;
            let (ya, yb) = (y + dy, y + dy * CUT_MARK_MM);
            fill(
                &mut frame,
                x - line / 2.0,
                ya.min(yb),
                x + line / 2.0,
                ya.max(yb),
            )?;
        }
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::{DetectorTuning, MarkerDetector};

    fn spec(dictionary: Dictionary, ids: Vec<u32>, side_mm: f64) -> SheetSpec {
        SheetSpec {
            dictionary,
            ids,
            side_mm,
            paper: Paper::A4,
            margin_mm: 10.0,
        }
    }

    /// The filled rectangles of a content stream, in points: `x y w h re f`.
    fn filled_rects(content: &str) -> Vec<[f64; 4]> {
        content
            .lines()
            .filter(|line| line.ends_with(" re f"))
            .map(|line| {
                let v: Vec<f64> = line
                    .split_whitespace()
                    .take(4)
                    .map(|t| t.parse().unwrap())
                    .collect();
                [v[0], v[1], v[2], v[3]]
            })
            .collect()
    }

    /// Splits the PDF's page content streams out of the file (each follows its dictionary's
    /// `>>` and ends at `endstream`).
    fn page_streams(pdf: &str) -> Vec<&str> {
        pdf.split(">>\nstream\n")
            .skip(1)
            .map(|rest| rest.split("endstream").next().unwrap())
            .collect()
    }

    #[test]
    fn pdf_marker_side_measures_the_requested_millimetres() {
        for (dictionary, side_mm) in [
            (Dictionary::Dict4x4_50, 100.0),
            (Dictionary::Dict6x6_250, 37.5),
            (Dictionary::ArucoOriginal, 50.0),
        ] {
            let sheet = spec(dictionary, vec![1, 2, 3, 4], side_mm);
            let pdf = String::from_utf8(write_pdf(&sheet).unwrap()).unwrap();
            assert!(pdf.starts_with("%PDF-1.4"));
            assert!(
                pdf.contains("/MediaBox [0 0 595.2756 841.8898]"),
                "A4 in points"
            );
            // Group the rectangles of each marker by its placement and measure the black
            // square's extent on paper.
            let placements = sheet.layout().unwrap();
            let streams = page_streams(&pdf);
            let mut measured = 0;
            for placement in &placements {
                let rects = filled_rects(streams[placement.page]);
                let (x0, y0) = (placement.x_mm * PT_PER_MM, placement.y_mm * PT_PER_MM);
                let side_pt = side_mm * PT_PER_MM;
                let mine: Vec<_> = rects
                    .iter()
                    .filter(|r| {
                        r[0] >= x0 - 0.01
                            && r[0] + r[2] <= x0 + side_pt + 0.01
                            && r[1] >= y0 - 0.01
                            && r[1] + r[3] <= y0 + side_pt + 0.01
                    })
                    .collect();
                let left = mine.iter().map(|r| r[0]).fold(f64::INFINITY, f64::min);
                let right = mine.iter().map(|r| r[0] + r[2]).fold(0.0, f64::max);
                let bottom = mine.iter().map(|r| r[1]).fold(f64::INFINITY, f64::min);
                let top = mine.iter().map(|r| r[1] + r[3]).fold(0.0, f64::max);
                let (width_mm, height_mm) =
                    ((right - left) / PT_PER_MM, (top - bottom) / PT_PER_MM);
                assert!(
                    (width_mm - side_mm).abs() < 0.1 && (height_mm - side_mm).abs() < 0.1,
                    "{dictionary:?} id {}: {width_mm} × {height_mm} mm, want {side_mm}",
                    placement.id
                );
                let label = format!("{} id {}", dictionary_name(dictionary), placement.id);
                assert!(streams[placement.page].contains(&label), "{label}");
                measured += 1;
            }
            assert_eq!(measured, 4);
        }
    }

    #[test]
    fn pdf_modules_reproduce_the_dictionary_bits() {
        let sheet = spec(Dictionary::Dict4x4_50, vec![7], 60.0);
        let pdf = String::from_utf8(write_pdf(&sheet).unwrap()).unwrap();
        let rects = filled_rects(page_streams(&pdf)[0]);
        let placement = sheet.layout().unwrap()[0];
        let module_pt = sheet.module_mm() * PT_PER_MM;
        let modules = marker_modules(Dictionary::Dict4x4_50, 7).unwrap();
        let n = modules.len();
        for (row, bits) in modules.iter().enumerate() {
            for (column, &black) in bits.iter().enumerate() {
                let cx = placement.x_mm * PT_PER_MM + (column as f64 + 0.5) * module_pt;
                let cy = placement.y_mm * PT_PER_MM + ((n - 1 - row) as f64 + 0.5) * module_pt;
                let covered = rects
                    .iter()
                    .any(|r| cx > r[0] && cx < r[0] + r[2] && cy > r[1] && cy < r[1] + r[3]);
                assert_eq!(covered, black, "module ({row}, {column})");
            }
        }
    }

    #[test]
    fn many_markers_flow_onto_more_pages_and_bad_requests_are_refused() {
        let sheet = spec(Dictionary::Dict4x4_50, (0..20).collect(), 80.0);
        let placements = sheet.layout().unwrap();
        assert!(placements.last().unwrap().page >= 1);
        let pdf = String::from_utf8(write_pdf(&sheet).unwrap()).unwrap();
        let pages = placements.last().unwrap().page + 1;
        assert!(pdf.contains(&format!("/Count {pages}")));
        assert!(
            spec(Dictionary::Dict4x4_50, vec![50], 50.0)
                .validate()
                .is_err()
        );
        assert!(
            spec(Dictionary::Dict4x4_50, vec![], 50.0)
                .validate()
                .is_err()
        );
        assert!(
            spec(Dictionary::Dict4x4_50, vec![1], 300.0)
                .validate()
                .is_err()
        );
        assert!(
            spec(Dictionary::Dict4x4_50, vec![1], -1.0)
                .validate()
                .is_err()
        );
        assert_eq!(
            dictionary_from_name("dict_6x6_250"),
            Some(Dictionary::Dict6x6_250)
        );
        assert_eq!(dictionary_from_name("DICT_7X7_50"), None);
    }

    #[test]
    fn png_sheet_is_detected_with_the_requested_side_in_pixels() {
        let dpi = 150.0;
        let sheet = spec(Dictionary::Dict5x5_100, vec![3, 14, 15], 40.0);
        let frame = render_png_page(&sheet, dpi).unwrap();
        let mut detector =
            MarkerDetector::new(Dictionary::Dict5x5_100, DetectorTuning::OpenCvDefaults).unwrap();
        let found = detector.detect(&frame, None).unwrap();
        let mut ids: Vec<u32> = found.iter().map(|m| m.id).collect();
        ids.sort_unstable();
        assert_eq!(ids, vec![3, 14, 15]);
        let want_px = 40.0 / 25.4 * dpi;
        for marker in &found {
            assert!(
                (marker.side_px() - want_px).abs() < 1.5,
                "side {} px, want {want_px}",
                marker.side_px()
            );
        }
    }
}
