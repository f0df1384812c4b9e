//! The robustness heat map: variants down, policies across, each cell coloured by its success
//! rate (red 0 % → green 100 %) and labelled with it.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::Result;
use crate::study::plots::{fonts, plot_error};

/// Red → yellow → green for ≤ 50 → 75 → 100 %: the differences that matter are near the top.
fn colour(success_pct: f64) -> RGBColor {
    let t = ((success_pct - 50.0) / 50.0).clamp(0.0, 1.0);
    let (r, g) = if t < 0.5 {
        (230.0, 60.0 + 2.0 * t * 160.0)
    } else {
        (
            230.0 - 2.0 * (t - 0.5) * 180.0,
            220.0 - 2.0 * (t - 0.5) * 40.0,
        )
    };
    RGBColor(r as u8, g as u8, 70)
}

const TITLE: &str = "success % per variant and policy (red ≤ 50, yellow 75, green 100)";

/// Column labels longer than this (characters at 13 px) do not fit in one cell.
const HEAD_CHARS: usize = 16;

/// `label` in lines of at most `width` characters, broken between words; a longer word is
/// broken after its underscores (a part longer than `width` keeps a line to itself).
fn wrap_words(label: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in label.split_whitespace() {
        for (k, part) in word_parts(word, width).into_iter().enumerate() {
            match lines.last_mut() {
                Some(line)
                    if k == 0 && line.chars().count() + 1 + part.chars().count() <= width =>
                {
                    line.push(' ');
                    line.push_str(&part);
                }
                _ => lines.push(part),
            }
        }
    }
    lines
}

/// `word` in pieces of at most `width` characters cut after underscores, or whole.
fn word_parts(word: &str, width: usize) -> Vec<String> {
    let mut parts: Vec<String> = Vec::new();
    for piece in word.split_inclusive('_') {
        match parts.last_mut() {
            Some(part) if part.chars().count() + piece.chars().count() <= width => {
                part.push_str(piece)
            }
            _ => parts.push(piece.to_string()),
        }
    }
    parts
}

/// `success[row][col]` in %, with row and column labels.
pub fn success_heatmap(
    path: &Path,
    rows: &[String],
    cols: &[String],
    success: &[Vec<f64>],
) -> Result<()> {
    fonts();
    let (cell_w, cell_h, left, top) = (120i32, 34i32, 230i32, 70i32);
    // Wide enough for the title too: a table of one or two policies is narrower than it.
    let title_font = ("sans-serif", 18).into_font();
    let title_w = title_font.box_size(TITLE).map_or(600, |(w, _)| w as i32);
    let width = (left + cell_w * cols.len() as i32).max(20 + title_w) + 20;
    let width = width as u32;
    let height = (top + cell_h * rows.len() as i32 + 20) as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    let err = |e| plot_error(path, e);
    root.fill(&WHITE).map_err(err)?;
    let centre =
        TextStyle::from(("sans-serif", 15).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    let head =
        TextStyle::from(("sans-serif", 13).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
    let side =
        TextStyle::from(("sans-serif", 14).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
    root.draw(&Text::new(TITLE, (20, 18), title_font))
        .map_err(err)?;
    for (j, c) in cols.iter().enumerate() {
        let x = left + cell_w * j as i32 + cell_w / 2;
        let lines = wrap_words(c, HEAD_CHARS);
        for (k, line) in lines.iter().rev().enumerate() {
            let y = top - 6 - 16 * k as i32;
            root.draw(&Text::new(line.to_string(), (x, y), head.clone()))
                .map_err(err)?;
        }
    }
    for (i, r) in rows.iter().enumerate() {
        let y = top + cell_h * i as i32;
        root.draw(&Text::new(
            r.clone(),
            (left - 8, y + cell_h / 2),
            side.clone(),
        ))
        .map_err(err)?;
        for (j, &s) in success[i].iter().enumerate() {
            let x = left + cell_w * j as i32;
            root.draw(&Rectangle::new(
                [(x + 1, y + 1), (x + cell_w - 1, y + cell_h - 1)],
                colour(s).filled(),
            ))
            .map_err(err)?;
            root.draw(&Text::new(
                format!("{s:.0}"),
                (x + cell_w / 2, y + cell_h / 2),
                centre.clone(),
            ))
            .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With one policy the grid is narrower than the title: the image widens to hold it.
    #[test]
    fn the_title_fits_a_table_of_one_policy() {
        let path = std::env::temp_dir().join(format!("pegrl-heatmap-{}.png", std::process::id()));
        let rows = ["nominal".to_string()];
        success_heatmap(&path, &rows, &["UR5e agent".to_string()], &[vec![100.0]]).unwrap();
        let (width, _) = image::image_dimensions(&path).unwrap();
        fonts();
        let (title_w, _) = ("sans-serif", 18).into_font().box_size(TITLE).unwrap();
        assert!(
            title_w > 230 + 120,
            "the title ({title_w} px) is wider than one column"
        );
        assert!(
            width >= 20 + title_w + 20,
            "{width} px wide, title {title_w} px"
        );
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn labels_wrap_between_words_and_after_underscores() {
        assert_eq!(
            wrap_words("ur5e_layernorm seed 0", 16),
            ["ur5e_layernorm", "seed 0"]
        );
        assert_eq!(wrap_words("spiral, ur5e", 16), ["spiral, ur5e"]);
        assert_eq!(
            wrap_words("averyveryverylongword x", 5),
            ["averyveryverylongword", "x"]
        );
        assert_eq!(
            wrap_words("panda_from_ur5e_layernorm seed 1", 16),
            ["panda_from_ur5e_", "layernorm seed 1"]
        );
        assert_eq!(wrap_words("a_b c", 16), ["a_b c"]);
    }
}
