//! The drawing of one panel: its axis ranges and coordinate types, the
//! layout of its labels and ticks, the mesh, the lines and the legend.

use anyhow::Result;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::axis::{x_range, y_range, TickFormat};
use super::output::{font_px, Area, FONT};
use super::prepare::{prepare, widen, Prepared};
use super::{PanelSpec, Scale};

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

pub(super) fn draw_panel(area: &Area, spec: &PanelSpec) -> Result<()> {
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

    let (x0, x1) = x_range(x_data, spec.x_scale);
    let (y0, y1) = y_range(y_data, spec.y_scale);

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

    /// Tick labels and legend text.
    fn label_style(&self) -> TextStyle<'static> {
        TextStyle::from((FONT, self.label_px).into_font())
    }

    /// Axis descriptions.
    fn desc_style(&self) -> TextStyle<'static> {
        TextStyle::from((FONT, self.desc_px).into_font())
    }
}

fn px_clamp(v: f64, lo: f64, hi: f64) -> u32 {
    v.clamp(lo, hi).round() as u32
}

type Chart<'a, 'b, X, Y> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>;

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
    let axes = AxisLayout::measure(area, spec, &sz, &x_coord, &y_coord)?;
    let legend_corner = quietest_corner(prepared, &x_coord, &y_coord);
    let mut chart = build_chart(area, spec, &sz, &axes, x_coord, y_coord)?;
    draw_mesh(&mut chart, spec, &sz, &axes)?;
    if spec.unity_gain_line {
        draw_unity_gain_line(&mut chart)?;
    }
    if draw_lines(&mut chart, spec, prepared, &sz)? {
        draw_legend(&mut chart, legend_corner, &sz)?;
    }
    Ok(())
}

/// Label areas and tick labels of one panel, measured from the text that
/// will be drawn.
struct AxisLayout {
    x_area: u32,
    y_area: u32,
    n_x: usize,
    n_y: usize,
    x_fmt: TickFormat,
    y_fmt: TickFormat,
}

impl AxisLayout {
    fn measure<X, Y>(
        area: &Area,
        spec: &PanelSpec,
        sz: &Sizes,
        x_coord: &X,
        y_coord: &Y,
    ) -> Result<Self>
    where
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        let (area_w, area_h) = area.dim_in_pixel();
        let label_style = sz.label_style();
        let desc_style = sz.desc_style();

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
        let y_fmt = TickFormat::new(spec.y_scale, y_coord, n_y);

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
        let x_fmt = TickFormat::new(spec.x_scale, x_coord, n_x);
        Ok(AxisLayout {
            x_area,
            y_area,
            n_x,
            n_y,
            x_fmt,
            y_fmt,
        })
    }
}

fn build_chart<'a, 'b, X, Y>(
    area: &'a Area<'b>,
    spec: &PanelSpec,
    sz: &Sizes,
    axes: &AxisLayout,
    x_coord: X,
    y_coord: Y,
) -> Result<Chart<'a, 'b, X, Y>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(sz.margin_px)
        .margin_right(sz.margin_px * 2)
        .x_label_area_size(axes.x_area)
        .y_label_area_size(axes.y_area);
    if !spec.caption.is_empty() {
        builder.caption(spec.caption, (FONT, sz.caption_px));
    }
    Ok(builder.build_cartesian_2d(x_coord, y_coord)?)
}

fn draw_mesh<X, Y>(
    chart: &mut Chart<X, Y>,
    spec: &PanelSpec,
    sz: &Sizes,
    axes: &AxisLayout,
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let x_label_fmt = |v: &f64| axes.x_fmt.format(*v);
    let y_label_fmt = |v: &f64| axes.y_fmt.format(*v);
    chart
        .configure_mesh()
        .x_labels(axes.n_x)
        .y_labels(axes.n_y)
        .max_light_lines(4)
        .x_label_formatter(&x_label_fmt)
        .y_label_formatter(&y_label_fmt)
        .bold_line_style(RGBColor(200, 200, 200).stroke_width(1))
        .light_line_style(RGBColor(238, 238, 238).stroke_width(1))
        .axis_style(BLACK.stroke_width(1))
        .label_style(sz.label_style())
        .axis_desc_style(sz.desc_style())
        .x_desc(spec.x_label)
        .y_desc(spec.y_label)
        .draw()?;
    Ok(())
}

/// A dashed 0 dB line, where 0 lies inside the y range.
fn draw_unity_gain_line<X, Y>(chart: &mut Chart<X, Y>) -> Result<()>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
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
    Ok(())
}

/// Draws every line of the panel in its palette colour; returns whether any
/// of them has a legend entry.
fn draw_lines<X, Y>(
    chart: &mut Chart<X, Y>,
    spec: &PanelSpec,
    prepared: &[Prepared],
    sz: &Sizes,
) -> Result<bool>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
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
    Ok(any_label)
}

fn draw_legend<'a, 'b: 'a, X, Y>(
    chart: &mut Chart<'a, 'b, X, Y>,
    corner: SeriesLabelPosition,
    sz: &Sizes,
) -> Result<()>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(corner)
        .margin(sz.margin_px.max(4))
        .legend_area_size(sz.label_px * 3)
        .label_font(sz.label_style())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.6))
        .draw()?;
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
