//! PNG plots of simulation results (time histories, amplitude spectra and
//! transmissibility curves) drawn with `plotters`.
//!
//! The DejaVu Sans font is embedded in the binary and registered with
//! plotters' `ab_glyph` text renderer on first use, so plotting works on
//! machines (CI runners, containers) that have no system fonts at all.
//!
//! Every entry point tolerates bad data rather than failing a whole run over
//! one plot: non-finite samples break the line, mismatched `x`/`y` lengths use
//! the shorter one, and empty or constant data still get a readable axis.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

use anyhow::{bail, Context, Result};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

/// One line on a panel.
#[derive(Debug, Clone, Copy)]
pub struct Line<'a> {
    /// Legend text; an empty label leaves the line out of the legend.
    pub label: &'a str,
    /// x values (time in s, or frequency in Hz)
    pub x: &'a [f64],
    /// y values, in the unit named by the panel's `y_label`.
    pub y: &'a [f64],
}

/// One panel of a grid.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// Panel caption, e.g. "x".
    pub title: &'a str,
    /// y axis label including the unit, e.g. "acceleration (m/s²)".
    pub y_label: &'a str,
    /// Lines drawn on this panel; line `i` has the same colour in every panel.
    pub lines: Vec<Line<'a>>,
}

/// A grid of panels (2 columns × 3 rows for six panels; any count works: ceil(n/2) rows),
/// linear axes, shared x label, a legend in every panel, distinct colours per line index
/// (same colour for the same line index across panels). Writes a PNG of `width`×`height` px.
///
/// A single panel fills the whole width. The x label is written under the
/// bottom panel of each column only. The image format follows the file
/// extension, so `path` should end in `.png`.
pub fn grid_png(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    width: u32,
    height: u32,
) -> Result<()> {
    render(path, width, height, |root| {
        draw_grid(root, title, x_label, panels, Scale::Linear, Scale::Linear)
    })
}

/// Same, but log-scaled x axis and log-scaled y axis (for amplitude spectra); values <= 0
/// or non-finite are skipped; x range from the smallest positive x to the largest.
///
/// The y axis is limited to 10 decades below the largest value, so a single
/// numerically-zero bin (e.g. 1e-18 left after mean removal) cannot squash
/// the rest of the spectrum; values below that floor are drawn on the floor.
pub fn grid_png_loglog(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    width: u32,
    height: u32,
) -> Result<()> {
    render(path, width, height, |root| {
        draw_grid(root, title, x_label, panels, Scale::Log, Scale::Log)
    })
}

/// A single panel with log x (Hz) and linear y (dB), for transmissibility curves.
///
/// Axis labels are "frequency (Hz)" and "magnitude (dB)"; a dashed 0 dB line
/// marks unity gain whenever it lies inside the y range. Points with x <= 0
/// or non-finite values are skipped.
pub fn bode_png(path: &Path, title: &str, lines: &[Line], width: u32, height: u32) -> Result<()> {
    render(path, width, height, |root| {
        let body = title_area(root, title)?;
        let spec = PanelSpec {
            caption: "",
            x_label: "frequency (Hz)",
            y_label: "magnitude (dB)",
            lines,
            x_scale: Scale::Log,
            y_scale: Scale::Linear,
            unity_gain_line: true,
        };
        draw_panel(&body, &spec)
    })
}

// ---------------------------------------------------------------------------
// Font and output plumbing

/// Family name under which the embedded font is registered; plotters' own
/// defaults (legend, mesh) ask for "sans-serif", so that is the one that must
/// resolve.
const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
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
const MIN_SIDE_PX: u32 = 64;
/// The backend allocates 3 bytes per pixel up front; this keeps a typo in a
/// size from aborting the process on allocation failure (~300 MB at the cap).
const MAX_PIXELS: u64 = 100_000_000;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn render<F>(path: &Path, width: u32, height: u32, draw: F) -> Result<()>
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

// ---------------------------------------------------------------------------
// Layout

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scale {
    Linear,
    Log,
}

struct PanelSpec<'s, 'a> {
    caption: &'s str,
    x_label: &'s str,
    y_label: &'s str,
    lines: &'s [Line<'a>],
    x_scale: Scale,
    y_scale: Scale,
    unity_gain_line: bool,
}

fn title_px(area: &Area) -> u32 {
    let (w, h) = area.dim_in_pixel();
    font_px(f64::from(w.min(h)) * 0.04, 12.0, 36.0)
}

/// Draws the figure title and returns the area left below it. The extra top
/// margin keeps ascenders from touching the image edge, which plotters'
/// `titled` (at most 5 px padding) does not guarantee.
fn title_area<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>> {
    let px = title_px(root);
    let padded = root.margin(px / 3, 0, 0, 0);
    Ok(padded.titled(title, (FONT, px))?)
}

/// Font sizes are rounded to even pixel counts: plotters 0.3.7 positions each
/// glyph at `size / 2 + top` truncated to an integer, so odd sizes put some
/// glyphs (notably the decimal point) a pixel off the baseline.
fn font_px(v: f64, lo: f64, hi: f64) -> u32 {
    (v.clamp(lo, hi) / 2.0).round() as u32 * 2
}

fn px_clamp(v: f64, lo: f64, hi: f64) -> u32 {
    v.clamp(lo, hi).round() as u32
}

fn draw_grid(
    root: &Area,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    x_scale: Scale,
    y_scale: Scale,
) -> Result<()> {
    let body = title_area(root, title)?;
    if panels.is_empty() {
        let (w, h) = body.dim_in_pixel();
        let grey = BLACK.mix(0.6);
        let style = TextStyle::from((FONT, title_px(root)).into_font())
            .color(&grey)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ));
        body.draw_text("(no panels)", &style, (w as i32 / 2, h as i32 / 2))?;
        return Ok(());
    }
    let cols = if panels.len() == 1 { 1 } else { 2 };
    let rows = panels.len().div_ceil(cols);
    let areas = body.split_evenly((rows, cols));
    for (i, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
        // Only the lowest panel of each column carries the shared x label.
        let bottom_of_column = i + cols >= panels.len();
        let spec = PanelSpec {
            caption: panel.title,
            x_label: if bottom_of_column { x_label } else { "" },
            y_label: panel.y_label,
            lines: &panel.lines,
            x_scale,
            y_scale,
            unity_gain_line: false,
        };
        draw_panel(area, &spec)?;
    }
    Ok(())
}

/// tab10: distinguishable, colour-blind tolerant, and familiar to readers of
/// matplotlib plots.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn draw_panel(area: &Area, spec: &PanelSpec) -> Result<()> {
    let prepared: Vec<Prepared> = spec
        .lines
        .iter()
        .map(|l| prepare(l, spec.x_scale, spec.y_scale))
        .collect();

    let merge = |a: Option<(f64, f64)>, b: Option<(f64, f64)>| match (a, b) {
        (Some((lo, hi)), Some(_)) => Some(widen(Some(widen(b, lo)), hi)),
        (a, None) => a,
        (None, b) => b,
    };
    let x_data = prepared.iter().fold(None, |acc, p| merge(acc, p.x_range));
    let y_data = prepared.iter().fold(None, |acc, p| merge(acc, p.y_range));

    let (x0, x1) = match spec.x_scale {
        Scale::Linear => linear_range(x_data, 0.0),
        Scale::Log => log_range(x_data, false),
    };
    let (y0, y1) = match spec.y_scale {
        Scale::Linear => linear_range(y_data, 0.05),
        Scale::Log => {
            let floored = y_data.map(|(lo, hi)| (lo.max(hi * LOG_Y_FLOOR), hi));
            log_range(floored, true)
        }
    };

    // Monomorphise once per axis combination; the drawing code is shared.
    match (spec.x_scale, spec.y_scale) {
        (Scale::Linear, Scale::Linear) => draw_chart(
            area,
            spec,
            &prepared,
            RangedCoordf64::from(x0..x1),
            RangedCoordf64::from(y0..y1),
        ),
        (Scale::Log, Scale::Log) => draw_chart(
            area,
            spec,
            &prepared,
            LogCoord::from((x0..x1).log_scale()),
            LogCoord::from((y0..y1).log_scale()),
        ),
        (Scale::Log, Scale::Linear) => draw_chart(
            area,
            spec,
            &prepared,
            LogCoord::from((x0..x1).log_scale()),
            RangedCoordf64::from(y0..y1),
        ),
        (Scale::Linear, Scale::Log) => draw_chart(
            area,
            spec,
            &prepared,
            RangedCoordf64::from(x0..x1),
            LogCoord::from((y0..y1).log_scale()),
        ),
    }
}

/// Font sizes and spacing for one panel, scaled with its pixel size so both
/// thumbnails and report-sized figures stay legible.
struct Sizes {
    label_px: u32,
    desc_px: u32,
    caption_px: u32,
    stroke_px: u32,
    margin_px: u32,
}

impl Sizes {
    fn for_area(area: &Area) -> Self {
        let (w, h) = area.dim_in_pixel();
        let s = f64::from(w).min(f64::from(h) * 1.6);
        let label = s * 0.036;
        Sizes {
            label_px: font_px(label, 8.0, 18.0),
            desc_px: font_px(label * 1.1, 8.0, 20.0),
            caption_px: font_px(label * 1.3, 10.0, 24.0),
            stroke_px: px_clamp(s / 400.0, 1.0, 3.0),
            margin_px: px_clamp(s * 0.02, 3.0, 12.0),
        }
    }
}

fn draw_chart<X, Y>(
    area: &Area,
    spec: &PanelSpec,
    prepared: &[Prepared],
    x_coord: X,
    y_coord: Y,
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let sz = Sizes::for_area(area);
    let (area_w, area_h) = area.dim_in_pixel();
    let label_style = TextStyle::from((FONT, sz.label_px).into_font());
    let desc_style = TextStyle::from((FONT, sz.desc_px).into_font());

    let desc_h = |text: &str| -> Result<u32> {
        if text.is_empty() {
            Ok(0)
        } else {
            Ok(area.estimate_text_size(text, &desc_style)?.1 + sz.margin_px)
        }
    };
    // Label areas are capped so tiny panels still keep a plotting area.
    let x_area = (sz.label_px * 2 + desc_h(spec.x_label)?).min(area_h * 2 / 5);
    let caption_h = if spec.caption.is_empty() {
        0
    } else {
        sz.caption_px + sz.margin_px
    };

    // Tick density follows the plot size: roughly one label per 2.5 text
    // heights vertically and per five horizontally.
    let plot_h = area_h.saturating_sub(x_area + caption_h + 2 * sz.margin_px);
    let n_y = ((plot_h * 2 / (sz.label_px * 5).max(1)) as usize).clamp(2, 10);
    let y_fmt = TickFormat::new(spec.y_scale, &y_coord, n_y);

    // The y label area is sized from the tick labels actually drawn, so long
    // labels are never clipped and short ones waste no space.
    let widest_y_tick = y_fmt
        .labels
        .iter()
        .map(|t| area.estimate_text_size(t, &label_style).map(|(w, _)| w))
        .try_fold(0u32, |m, w| w.map(|w| m.max(w)))?;
    let y_area = (widest_y_tick + sz.label_px + desc_h(spec.y_label)?).min(area_w * 2 / 5);
    let plot_w = area_w.saturating_sub(y_area + 3 * sz.margin_px);
    let n_x = ((plot_w / (sz.label_px * 5).max(1)) as usize).clamp(2, 10);
    let x_fmt = TickFormat::new(spec.x_scale, &x_coord, n_x);

    let legend_corner = quietest_corner(prepared, &x_coord, &y_coord);

    let mut builder = ChartBuilder::on(area);
    builder
        .margin(sz.margin_px)
        .margin_right(sz.margin_px * 2)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area);
    if !spec.caption.is_empty() {
        builder.caption(spec.caption, (FONT, sz.caption_px));
    }
    let mut chart = builder.build_cartesian_2d(x_coord, y_coord)?;

    let x_label_fmt = |v: &f64| x_fmt.format(*v);
    let y_label_fmt = |v: &f64| y_fmt.format(*v);
    chart
        .configure_mesh()
        .x_labels(n_x)
        .y_labels(n_y)
        .max_light_lines(4)
        .x_label_formatter(&x_label_fmt)
        .y_label_formatter(&y_label_fmt)
        .bold_line_style(RGBColor(200, 200, 200).stroke_width(1))
        .light_line_style(RGBColor(238, 238, 238).stroke_width(1))
        .axis_style(BLACK.stroke_width(1))
        .label_style(label_style.clone())
        .axis_desc_style(desc_style)
        .x_desc(spec.x_label)
        .y_desc(spec.y_label)
        .draw()?;

    if spec.unity_gain_line {
        let (x0, x1) = (chart.x_range().start, chart.x_range().end);
        let (y0, y1) = (chart.y_range().start, chart.y_range().end);
        if y0 < 0.0 && y1 > 0.0 {
            chart.draw_series(DashedLineSeries::new(
                vec![(x0, 0.0), (x1, 0.0)],
                8,
                5,
                BLACK.mix(0.55).stroke_width(1),
            ))?;
        }
    }

    let mut any_label = false;
    for (idx, (line, prep)) in spec.lines.iter().zip(prepared).enumerate() {
        let runs = &prep.runs;
        let color = PALETTE[idx % PALETTE.len()];
        let style = color.stroke_width(sz.stroke_px);
        let marker_px = sz.stroke_px + 2;

        // Each segment is its own path: plotters fills a wide polyline as one
        // polygon, and where the line doubles back on itself (spectral peaks,
        // fast oscillations) the overlapping parts cancel and leave holes.
        // Two-point paths cannot overlap themselves.
        let segments = runs.iter().flat_map(|run| {
            run.windows(2)
                .map(move |w| PathElement::new(vec![w[0], w[1]], style))
        });
        // The series exists even when empty, so a line without drawable data
        // still gets a legend entry saying so instead of silently vanishing.
        let anno = chart.draw_series(segments)?;
        if !line.label.is_empty() {
            any_label = true;
            let text = if runs.is_empty() {
                format!("{} (no data)", line.label)
            } else {
                line.label.to_string()
            };
            let legend_len = sz.label_px as i32 * 2;
            anno.label(text)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + legend_len, y)], style));
        }
        // A run of one point has no segment to stroke; mark it so isolated
        // samples (or a single-sample line) remain visible.
        chart.draw_series(
            runs.iter()
                .filter(|r| r.len() == 1)
                .map(|r| Circle::new(r[0], marker_px, color.filled())),
        )?;
    }

    if any_label {
        chart
            .configure_series_labels()
            .position(legend_corner)
            .margin(sz.margin_px.max(4))
            .legend_area_size(sz.label_px * 3)
            .label_font(label_style)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.6))
            .draw()?;
    }
    Ok(())
}

/// Corner of the plot with the fewest data points, so the legend box hides
/// as little data as possible (a cheap version of matplotlib's "best").
fn quietest_corner<X, Y>(prepared: &[Prepared], x_coord: &X, y_coord: &Y) -> SeriesLabelPosition
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    const FULL: i32 = 1000;
    // Pixel-like mapping on a 0..FULL square; y grows upwards here.
    let mut counts = [0usize; 4]; // upper right, upper left, lower right, lower left
    for &(x, y) in prepared.iter().flat_map(|p| p.runs.iter().flatten()) {
        let u = x_coord.map(&x, (0, FULL));
        let v = y_coord.map(&y, (0, FULL));
        let right = u > FULL * 55 / 100;
        let left = u < FULL * 45 / 100;
        let upper = v > FULL * 65 / 100;
        let lower = v < FULL * 35 / 100;
        if upper && right {
            counts[0] += 1;
        }
        if upper && left {
            counts[1] += 1;
        }
        if lower && right {
            counts[2] += 1;
        }
        if lower && left {
            counts[3] += 1;
        }
    }
    // Ties go to the upper right, the conventional legend spot.
    let best = (0..4).fold(0, |b, i| if counts[i] < counts[b] { i } else { b });
    match best {
        0 => SeriesLabelPosition::UpperRight,
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        _ => SeriesLabelPosition::LowerLeft,
    }
}

// ---------------------------------------------------------------------------
// Data preparation

/// Beyond this magnitude plotters' tick search and pixel mapping overflow to
/// inf/NaN (and its key-point loop may not terminate), so data are clamped.
const LINEAR_LIMIT: f64 = 1e300;
/// Log axes must stay strictly positive and finite for the same reason.
const LOG_MIN: f64 = 1e-300;
const LOG_MAX: f64 = 1e300;
/// Widest log axis, in decades; see `log_range`.
const MAX_LOG_DECADES: f64 = 300.0;
/// Dynamic range kept on a log y axis, as a fraction of the largest value.
const LOG_Y_FLOOR: f64 = 1e-10;
/// Above this many drawable points per line, min/max decimation kicks in.
const MAX_DRAWN_POINTS: usize = 4000;

/// Drawable points of one line, split into runs wherever a sample cannot be
/// drawn (non-finite, or <= 0 on a log axis) so gaps show as gaps instead of
/// a straight line bridging them.
struct Prepared {
    runs: Vec<Vec<(f64, f64)>>,
    /// Extremes of all drawable samples, taken before decimation so the axes
    /// cover the data exactly.
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
}

fn prepare(line: &Line, x_scale: Scale, y_scale: Scale) -> Prepared {
    let fit = |v: f64, scale: Scale| -> Option<f64> {
        if !v.is_finite() {
            return None;
        }
        match scale {
            Scale::Linear => Some(v.clamp(-LINEAR_LIMIT, LINEAR_LIMIT)),
            Scale::Log if v > 0.0 => Some(v.clamp(LOG_MIN, LOG_MAX)),
            Scale::Log => None,
        }
    };
    let points = || {
        line.x
            .iter()
            .zip(line.y.iter())
            .map(|(&x, &y)| fit(x, x_scale).zip(fit(y, y_scale)))
    };

    // Counting first lets the decimation run in the same pass that splits
    // runs, so a long line is never copied in full (6e6 samples = 96 MB).
    let total = points().flatten().count();
    // Each bucket contributes at most two points, so this lands at or below
    // the cap (plus one partial bucket per gap).
    let bucket = if total > MAX_DRAWN_POINTS {
        total.div_ceil(MAX_DRAWN_POINTS / 2)
    } else {
        1
    };

    let mut out = Prepared {
        runs: Vec::new(),
        x_range: None,
        y_range: None,
    };
    let mut current = Vec::new();
    let mut acc = MinMaxBucket::default();
    for p in points() {
        match p {
            Some(p) => {
                out.x_range = Some(widen(out.x_range, p.0));
                out.y_range = Some(widen(out.y_range, p.1));
                acc.push(p);
                if acc.count == bucket {
                    acc.flush_into(&mut current);
                }
            }
            None => {
                acc.flush_into(&mut current);
                if !current.is_empty() {
                    out.runs.push(std::mem::take(&mut current));
                }
            }
        }
    }
    acc.flush_into(&mut current);
    if !current.is_empty() {
        out.runs.push(current);
    }
    out
}

fn widen(range: Option<(f64, f64)>, v: f64) -> (f64, f64) {
    match range {
        None => (v, v),
        Some((lo, hi)) => (lo.min(v), hi.max(v)),
    }
}

/// Min/max decimation: of each bucket of consecutive samples only the lowest
/// and highest (in their original order) are kept, so peaks and spikes
/// survive where plain subsampling would drop them.
#[derive(Default)]
struct MinMaxBucket {
    count: usize,
    /// (sample index within the bucket, point)
    min: Option<(usize, (f64, f64))>,
    max: Option<(usize, (f64, f64))>,
}

impl MinMaxBucket {
    fn push(&mut self, p: (f64, f64)) {
        let i = self.count;
        self.count += 1;
        // Written as matches (not `Option::is_none_or`) to stay within the
        // workspace's rust-version 1.80.
        let new_min = match self.min {
            None => true,
            Some((_, m)) => p.1 < m.1,
        };
        if new_min {
            self.min = Some((i, p));
        }
        let new_max = match self.max {
            None => true,
            Some((_, m)) => p.1 > m.1,
        };
        if new_max {
            self.max = Some((i, p));
        }
    }

    fn flush_into(&mut self, out: &mut Vec<(f64, f64)>) {
        if let (Some(lo), Some(hi)) = (self.min, self.max) {
            let (first, second) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
            out.push(first.1);
            if second.0 != first.0 {
                out.push(second.1);
            }
        }
        *self = MinMaxBucket::default();
    }
}

/// Axis range for a linear axis, padded by `pad_frac` of the span. Constant
/// (or empty) data get a non-zero range so the axis and ticks still render.
fn linear_range(data: Option<(f64, f64)>, pad_frac: f64) -> (f64, f64) {
    let Some((lo, hi)) = data else {
        return (0.0, 1.0);
    };
    let span = hi - lo;
    let mid = 0.5 * lo + 0.5 * hi;
    // Spans this small relative to the value cannot be labelled distinctly,
    // and absolutely tiny spans underflow plotters' tick computation.
    if span <= (mid.abs() * 1e-9).max(1e-200) {
        let half = if mid.abs() > 1e-200 {
            mid.abs() * 0.1
        } else {
            1.0
        };
        return (mid - half, mid + half);
    }
    let pad = span * pad_frac;
    (lo - pad, hi + pad)
}

/// Axis range for a log axis. With `pad`, adds 5 % of the decade span on each
/// side. A range narrower than one decade is widened to whole decades,
/// because plotters only places log ticks from a power of ten upwards and
/// would otherwise leave the axis with one label or none.
fn log_range(data: Option<(f64, f64)>, pad: bool) -> (f64, f64) {
    let Some((lo, hi)) = data else {
        return (1.0, 10.0);
    };
    // Work in decades: the data are clamped to [LOG_MIN, LOG_MAX], so these
    // are finite, while ratios like hi / lo could overflow.
    let (lo_min, lo_max) = (LOG_MIN.log10(), LOG_MAX.log10());
    let (mut a, mut b) = (lo.log10(), hi.log10());
    if b - a < 1e-9 {
        a -= 0.5;
        b += 0.5;
    } else if pad {
        let d = 0.05 * (b - a);
        a -= d;
        b += d;
    }
    // Fewer than two decade ticks inside: widen to whole decades.
    const EPS: f64 = 1e-9;
    if (b + EPS).floor() - (a - EPS).ceil() < 1.0 {
        a = (a + EPS).floor();
        b = (b - EPS).ceil();
    }
    // A hair of slack lets a range that starts or ends exactly on a decade
    // (0.1 Hz, 100 Hz) get that tick: plotters locates it via ln/ln, which
    // can land just outside the range.
    a = (a - EPS).clamp(lo_min, lo_max - 1.0);
    b = (b + EPS).clamp(a + 1.0, lo_max);
    // plotters' log tick search loops over hi / lo, which must stay finite
    // (an infinite ratio never terminates); keep the upper decades.
    a = a.max(b - MAX_LOG_DECADES);
    (10f64.powf(a), 10f64.powf(b))
}

// ---------------------------------------------------------------------------
// Tick labels

/// Tick label formatting decided once per axis, so all labels on an axis use
/// the same number of decimals ("0.5", "1.0", "1.5" rather than "0.5", "1",
/// "1.5"), and very large or small magnitudes switch to scientific notation.
struct TickFormat {
    scale: Scale,
    sci: bool,
    decimals: usize,
    /// Values closer to zero than this print as zero (avoids "-0.0" and
    /// "1.2e-17" at the origin caused by accumulated rounding).
    zero_eps: f64,
    /// The labels that will be drawn, for sizing the label area.
    labels: Vec<String>,
}

impl TickFormat {
    fn new<R: Ranged<ValueType = f64>>(scale: Scale, coord: &R, n: usize) -> Self {
        let ticks = coord.key_points(n);
        let range = coord.range();
        let mut f = TickFormat {
            scale,
            sci: false,
            decimals: 0,
            zero_eps: 0.0,
            labels: Vec::new(),
        };
        if scale == Scale::Linear {
            let step = match ticks.as_slice() {
                [a, b, ..] => (b - a).abs(),
                _ => (range.end - range.start).abs(),
            };
            let step = if step > 0.0 && step.is_finite() {
                step
            } else {
                1.0
            };
            let mag = range.start.abs().max(range.end.abs());
            f.zero_eps = step * 1e-6;
            // The small epsilon keeps exact powers of ten (log10 = 1.0000001)
            // from asking for one decimal too many.
            if !(1e-3..1e5).contains(&mag) {
                f.sci = true;
                f.decimals = ((mag / step).log10() - 1e-6).ceil().clamp(0.0, 10.0) as usize;
            } else {
                f.decimals = (-step.log10() - 1e-6).ceil().clamp(0.0, 12.0) as usize;
            }
        }
        f.labels = ticks.iter().map(|v| f.format(*v)).collect();
        f
    }

    fn format(&self, v: f64) -> String {
        match self.scale {
            Scale::Log => format_log_tick(v),
            Scale::Linear => {
                let v = if v.abs() < self.zero_eps { 0.0 } else { v };
                if v == 0.0 && self.sci {
                    "0".to_string()
                } else if self.sci {
                    format!("{:.*e}", self.decimals, v)
                } else {
                    format!("{:.*}", self.decimals, v)
                }
            }
        }
    }
}

/// Log ticks are 1..9 times a power of ten; print them compactly ("0.01",
/// "200", "1e6") with the float noise of `10^k` arithmetic rounded away.
fn format_log_tick(v: f64) -> String {
    if !v.is_finite() || v <= 0.0 {
        return String::new();
    }
    let mut exp = v.log10().floor();
    // Rounding the mantissa (not the value) keeps this exact at 1e±300,
    // where scaling the value itself would underflow or overflow.
    let mut mantissa = ((v / 10f64.powf(exp)) * 1e4).round() / 1e4;
    if mantissa >= 10.0 {
        mantissa /= 10.0;
        exp += 1.0;
    }
    if (-3.0..5.0).contains(&exp) {
        // Plain decimal; the mantissa has at most 4 decimals, so this
        // precision reproduces it without float noise.
        let decimals = (4.0 - exp).max(0.0) as usize;
        let text = format!("{:.*}", decimals, mantissa * 10f64.powf(exp));
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    } else {
        format!("{mantissa}e{exp}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn tmp_png(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("maglev-plots-{}-{}.png", name, std::process::id()))
    }

    fn assert_png(path: &Path) {
        let meta = std::fs::metadata(path).unwrap();
        assert!(
            meta.len() > 1000,
            "{} is only {} bytes",
            path.display(),
            meta.len()
        );
        // Checked: the scratch file is not needed any more.
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn six_panel_time_grid() {
        let t: Vec<f64> = (0..5000).map(|k| k as f64 * 1e-3).collect();
        let names = ["x", "y", "z", "roll", "pitch", "yaw"];
        let sig: Vec<(Vec<f64>, Vec<f64>)> = (0..6)
            .map(|i| {
                let f = 1.0 + i as f64;
                let a: Vec<f64> = t
                    .iter()
                    .map(|t| (2.0 * std::f64::consts::PI * f * t).sin() * 0.2 * (i + 1) as f64)
                    .collect();
                let b: Vec<f64> = a.iter().map(|v| 0.8 * v + 0.01).collect();
                (a, b)
            })
            .collect();
        let panels: Vec<Panel> = names
            .iter()
            .zip(&sig)
            .map(|(n, (a, b))| Panel {
                title: n,
                y_label: "acceleration (m/s²)",
                lines: vec![
                    Line {
                        label: "reference",
                        x: &t,
                        y: a,
                    },
                    Line {
                        label: "measured",
                        x: &t,
                        y: b,
                    },
                ],
            })
            .collect();
        let path = tmp_png("grid");
        grid_png(&path, "Accelerations", "time (s)", &panels, 1400, 1200).unwrap();
        assert_png(&path);
    }

    #[test]
    fn loglog_grid() {
        let dt = 1e-3;
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * dt).collect();
        let s: Vec<f64> = t
            .iter()
            .map(|t| 0.3 * (2.0 * std::f64::consts::PI * 5.0 * t).sin() + 0.01 * (300.0 * t).sin())
            .collect();
        let (f, a) = maglev_analysis::spectrum::amplitude_spectrum(&s, dt);
        let a2: Vec<f64> = a.iter().map(|v| v * 0.5).collect();
        let panels: Vec<Panel> = ["x", "y", "z"]
            .iter()
            .map(|n| Panel {
                title: n,
                y_label: "amplitude (m/s²)",
                lines: vec![
                    Line {
                        label: "open loop",
                        x: &f,
                        y: &a,
                    },
                    Line {
                        label: "closed loop",
                        x: &f,
                        y: &a2,
                    },
                ],
            })
            .collect();
        let path = tmp_png("loglog");
        grid_png_loglog(
            &path,
            "Acceleration spectra",
            "frequency (Hz)",
            &panels,
            1200,
            900,
        )
        .unwrap();
        assert_png(&path);
    }

    #[test]
    fn bode_plot() {
        let f: Vec<f64> = (0..400)
            .map(|k| 0.1 * 10f64.powf(k as f64 / 100.0))
            .collect();
        let db = |zeta: f64| -> Vec<f64> {
            f.iter()
                .map(|f| {
                    let r = f / 8.0;
                    let num = 1.0 + (2.0 * zeta * r).powi(2);
                    let den = (1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2);
                    10.0 * (num / den).log10()
                })
                .collect()
        };
        let (a, b) = (db(0.1), db(0.5));
        let lines = [
            Line {
                label: "ζ = 0.1",
                x: &f,
                y: &a,
            },
            Line {
                label: "ζ = 0.5",
                x: &f,
                y: &b,
            },
        ];
        let path = tmp_png("bode");
        bode_png(&path, "Transmissibility", &lines, 1000, 650).unwrap();
        assert_png(&path);
    }

    #[test]
    fn edge_cases_do_not_panic() {
        let nan = [f64::NAN; 10];
        let idx: Vec<f64> = (0..10).map(f64::from).collect();
        let constant = [2.5; 10];
        let zeros = [0.0; 10];
        let huge = [1e308, -1e308, f64::MAX, f64::INFINITY, 5e-324];
        // Spans more decades than f64 can take as a ratio (used to hang
        // plotters' log tick search).
        let wide = [1e-200, 1.0, 1e300];
        let mut gappy: Vec<f64> = idx.iter().map(|v| v.sin()).collect();
        gappy[3] = f64::NAN;
        gappy[7] = f64::NEG_INFINITY;
        let panels = vec![
            Panel {
                title: "empty",
                y_label: "",
                lines: vec![Line {
                    label: "nothing",
                    x: &[],
                    y: &[],
                }],
            },
            Panel {
                title: "all NaN",
                y_label: "m",
                lines: vec![Line {
                    label: "nan",
                    x: &idx,
                    y: &nan,
                }],
            },
            Panel {
                title: "constant",
                y_label: "m",
                lines: vec![
                    Line {
                        label: "2.5",
                        x: &idx,
                        y: &constant,
                    },
                    Line {
                        label: "zero",
                        x: &idx,
                        y: &zeros,
                    },
                ],
            },
            Panel {
                title: "single point",
                y_label: "m",
                lines: vec![Line {
                    label: "one",
                    x: &[1.0],
                    y: &[3.0],
                }],
            },
            Panel {
                title: "mismatched / gaps / extremes",
                y_label: "m",
                lines: vec![
                    Line {
                        label: "short x",
                        x: &idx[..4],
                        y: &gappy,
                    },
                    Line {
                        label: "gappy",
                        x: &idx,
                        y: &gappy,
                    },
                    Line {
                        label: "",
                        x: &idx[..5],
                        y: &huge,
                    },
                    Line {
                        label: "wide",
                        x: &wide,
                        y: &wide,
                    },
                ],
            },
            Panel {
                title: "no lines",
                y_label: "m",
                lines: vec![],
            },
            Panel {
                title: "odd count",
                y_label: "m",
                lines: vec![Line {
                    label: "line 0",
                    x: &idx,
                    y: &idx,
                }],
            },
        ];
        for (name, log) in [("edge-lin", false), ("edge-log", true)] {
            let path = tmp_png(name);
            if log {
                grid_png_loglog(&path, "edge cases", "x", &panels, 900, 1100).unwrap();
            } else {
                grid_png(&path, "edge cases", "x", &panels, 900, 1100).unwrap();
            }
            assert_png(&path);
        }
        let path = tmp_png("edge-bode");
        bode_png(&path, "", &panels[4].lines, 400, 300).unwrap();
        assert_png(&path);
        let path = tmp_png("edge-none");
        grid_png(&path, "", "", &[], 300, 200).unwrap();
        assert_png(&path);
        let path = tmp_png("edge-tiny");
        grid_png(&path, "tiny", "t", &panels, MIN_SIDE_PX, MIN_SIDE_PX).unwrap();
        assert!(path.exists());
    }

    #[test]
    fn decimation_keeps_peaks_and_caps_points() {
        let n = 100_000;
        let x: Vec<f64> = (0..n).map(f64::from).collect();
        let mut y = vec![0.0; n as usize];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let runs = prepare(
            &Line {
                label: "",
                x: &x,
                y: &y,
            },
            Scale::Linear,
            Scale::Linear,
        );
        assert_eq!(runs.x_range, Some((0.0, f64::from(n - 1))));
        assert_eq!(runs.y_range, Some((-3.0, 7.0)));
        let pts: Vec<_> = runs.runs.into_iter().flatten().collect();
        assert!(pts.len() <= MAX_DRAWN_POINTS, "{} points", pts.len());
        assert!(pts.iter().any(|p| p.1 == 7.0));
        assert!(pts.iter().any(|p| p.1 == -3.0));
        assert!(pts.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn errors_name_the_path() {
        let path = std::env::temp_dir()
            .join("maglev-no-such-dir-for-plots")
            .join("out.png");
        let line = [Line {
            label: "a",
            x: &[0.0, 1.0],
            y: &[0.0, 1.0],
        }];
        let err = bode_png(&path, "t", &line, 400, 300).unwrap_err();
        assert!(
            format!("{err:#}").contains(&path.display().to_string()),
            "{err:#}"
        );
        let ok_dir = tmp_png("bad-size");
        let err = bode_png(&ok_dir, "t", &line, 0, 300).unwrap_err();
        assert!(format!("{err:#}").contains(&ok_dir.display().to_string()));
    }

    #[test]
    fn tick_formats() {
        assert_eq!(format_log_tick(1000.0), "1000");
        assert_eq!(format_log_tick(0.30000000000000004), "0.3");
        assert_eq!(format_log_tick(1e6), "1e6");
        assert_eq!(format_log_tick(2e-5), "2e-5");
        assert_eq!(format_log_tick(0.001), "0.001");
        assert_eq!(format_log_tick(1e290), "1e290");
        assert_eq!(format_log_tick(3e-300), "3e-300");
        assert_eq!(format_log_tick(99999.99999), "1e5");
        let f = TickFormat::new(Scale::Linear, &RangedCoordf64::from(0.0..2.0), 6);
        assert!(
            f.labels.iter().any(|l| l == "0.5" || l == "0.4"),
            "{:?}",
            f.labels
        );
        assert!(f.labels.iter().all(|l| l.contains('.')), "{:?}", f.labels);
        let f = TickFormat::new(Scale::Linear, &RangedCoordf64::from(-3e-6..3e-6), 6);
        assert!(
            f.labels.iter().all(|l| l == "0" || l.contains('e')),
            "{:?}",
            f.labels
        );
    }

    #[test]
    fn ranges_are_never_degenerate() {
        for data in [
            None,
            Some((1.0, 1.0)),
            Some((0.0, 0.0)),
            Some((-1e300, 1e300)),
        ] {
            let (lo, hi) = linear_range(data, 0.05);
            assert!(lo.is_finite() && hi.is_finite() && hi > lo, "{data:?}");
        }
        for data in [
            None,
            Some((1.0, 1.0)),
            Some((2.0, 8.0)),
            Some((1e-300, 1e300)),
        ] {
            let (lo, hi) = log_range(data, true);
            assert!(lo > 0.0 && hi.is_finite() && hi > lo, "{data:?}");
        }
    }
}
