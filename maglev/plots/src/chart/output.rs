//! Font and output plumbing: the embedded font, its registration with
//! plotters, font-size rounding, and the checked bitmap the entry points draw
//! into.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Family name under which the embedded font is registered; plotters' own
/// defaults (legend, mesh) ask for "sans-serif", so that is the one that must
/// resolve.
pub(super) const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../../../assets/DejaVuSans.ttf");
static FONT_INIT: Once = Once::new();
static FONT_OK: AtomicBool = AtomicBool::new(false);

fn ensure_font() -> Result<()> {
    FONT_INIT.call_once(|| {
        // Register the other generic families too, so that any plotters
        // default we did not override still finds a glyph source instead of
        // failing with "FontUnavailable".
        let ok = ["sans-serif", "serif", "monospace"].iter().all(|name| {
            plotters::style::register_font(name, FontStyle::Normal, FONT_BYTES).is_ok()
        });
        FONT_OK.store(ok, Ordering::Release);
    });
    if FONT_OK.load(Ordering::Acquire) {
        Ok(())
    } else {
        bail!("embedded font DejaVuSans.ttf could not be parsed")
    }
}

/// Smallest image side we can lay out axes, labels and a legend in.
pub(super) const MIN_SIDE_PX: u32 = 64;
/// The backend allocates 3 bytes per pixel up front; this keeps a typo in a
/// size from aborting the process on allocation failure (~300 MB at the cap).
const MAX_PIXELS: u64 = 100_000_000;

pub(super) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

pub(super) fn render<F>(path: &Path, width: u32, height: u32, draw: F) -> Result<()>
where
    F: FnOnce(&Area) -> Result<()>,
{
    let shown = path.display();
    if width < MIN_SIDE_PX || height < MIN_SIDE_PX {
        bail!(
            "cannot write plot {shown}: {width}x{height} px is too small \
             (minimum {MIN_SIDE_PX}x{MIN_SIDE_PX})"
        );
    }
    if u64::from(width) * u64::from(height) > MAX_PIXELS {
        bail!("cannot write plot {shown}: {width}x{height} px exceeds {MAX_PIXELS} pixels");
    }
    // The backend only touches the file system at the very end; checking now
    // gives a clear message instead of an image-encoder error after all the
    // drawing work.
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            bail!(
                "cannot write plot {shown}: directory {} does not exist",
                dir.display()
            );
        }
    }
    ensure_font().with_context(|| format!("cannot write plot {shown}"))?;

    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)
        .map_err(anyhow::Error::new)
        .and_then(|()| draw(&root))
        .and_then(|()| root.present().map_err(anyhow::Error::new))
        .with_context(|| format!("cannot write plot {shown}"))
}

/// Font sizes are rounded to even pixel counts: plotters 0.3.7 positions each
/// glyph at `size / 2 + top` truncated to an integer, so odd sizes put some
/// glyphs (notably the decimal point) a pixel off the baseline.
pub(super) fn font_px(v: f64, lo: f64, hi: f64) -> u32 {
    (v.clamp(lo, hi) / 2.0).round() as u32 * 2
}
