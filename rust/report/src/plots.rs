//! Figures as SVG and PNG with plotters. Text is drawn with DejaVu Sans
//! embedded in the binary (the `ab_glyph` backend), so plots render the
//! same on a machine without any system font.

pub use crate::error::DrawError;
use crate::error::{ReportError, Result};
use crate::files::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // DejaVu Sans is a valid TTF; a failure would only lose the text.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// A line with a shaded band (mean ± 2σ, or mean ± 2 std over seeds).
#[derive(Debug, Clone, Default)]
pub struct Band {
    /// Legend label.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Line.
    pub mean: Vec<f64>,
    /// Lower edge of the band.
    pub lo: Vec<f64>,
    /// Upper edge of the band.
    pub hi: Vec<f64>,
}

/// One panel of a figure.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// X axis label.
    pub xlabel: String,
    /// Y axis label.
    pub ylabel: String,
    /// Bands, each in its own colour.
    pub bands: Vec<Band>,
    /// Scatter points (x, y).
    pub points: Vec<(f64, f64)>,
    /// A dashed horizontal line (the best observation, as in the paper's figure).
    pub hline: Option<f64>,
    /// The y axis range, when the full range of the data would squash most
    /// of it (a bad start point); what lies outside is clipped.
    pub y_range: Option<(f64, f64)>,
    /// The x axis counts (iterations): ticks at whole numbers only.
    pub integer_x: bool,
}

/// A 2-D field over a grid.
#[derive(Debug, Clone, Default)]
pub struct Heat {
    /// Title.
    pub title: String,
    /// X label.
    pub xlabel: String,
    /// Y label.
    pub ylabel: String,
    /// Cell centres along x.
    pub xs: Vec<f64>,
    /// Cell centres along y.
    pub ys: Vec<f64>,
    /// Values, `values[i * ys.len() + j]` at (`xs[i]`, `ys[j]`).
    pub values: Vec<f64>,
    /// Points to mark.
    pub points: Vec<(f64, f64)>,
    /// Colour by log10 of the values (positive fields spanning decades, such
    /// as a learnt σ_ν that grows far from the data); the colour bar is
    /// labelled in the values themselves.
    pub log_scale: bool,
}

// Ten distinct colours (a task with later methods has seven or more).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

fn plot_err(path: &Path) -> impl Fn(DrawError) -> ReportError + '_ {
    move |source| ReportError::Plot {
        path: path.display().to_string(),
        source,
    }
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 * (1.0 + lo.abs()));
    (lo - pad, hi + pad)
}

/// Tick labels: short, without trailing zeros; exponent form for large or
/// tiny magnitudes (episode returns reach 10⁵–10⁶).
fn tick(v: &f64) -> String {
    let a = v.abs();
    // Below 1e-14 is a rounding error of a tick at zero (-5.551e-17).
    if a < 1e-14 {
        return "0".into();
    }
    if !(1e-3..1e4).contains(&a) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{e}");
    }
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn draw_panel<DB: DrawingBackend<ErrorType: 'static>>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> std::result::Result<(), DrawError> {
    let (x0, x1) = range(
        p.bands
            .iter()
            .flat_map(|b| b.x.iter().copied())
            .chain(p.points.iter().map(|q| q.0)),
    );
    let (y0, y1) = range(
        p.bands
            .iter()
            .flat_map(|b| b.lo.iter().chain(&b.hi).chain(&b.mean).copied())
            .chain(p.points.iter().map(|q| q.1))
            .chain(p.hline),
    );
    let (y0, y1) = match p.y_range {
        Some((a, b)) if a < b => (a - 0.05 * (b - a), b + 0.05 * (b - a)),
        _ => (y0, y1),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(DrawError::from)?;
    // A count axis gets at most one tick per whole number, so that the
    // ticks plotters chooses are whole numbers; any other is left blank.
    let whole = (x1.floor() - x0.ceil()).max(0.0) as usize + 1;
    let x_ticks = if p.integer_x { whole.clamp(2, 10) } else { 10 };
    let int_tick = |v: &f64| {
        if (v - v.round()).abs() < 1e-9 {
            tick(&v.round())
        } else {
            String::new()
        }
    };
    let x_fmt: &dyn Fn(&f64) -> String = if p.integer_x { &int_tick } else { &tick };
    chart
        .configure_mesh()
        .x_labels(x_ticks)
        .x_desc(&p.xlabel)
        .y_desc(&p.ylabel)
        .x_label_formatter(x_fmt)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(DrawError::from)?;
    // Every band's fill first, then the lines over them: the first line
    // widest and each later one narrower, dashed every other one, with a
    // marker of its own, so identical curves stay visible one on another.
    for (i, b) in p.bands.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let mut poly: Vec<(f64, f64)> = b.x.iter().zip(&b.hi).map(|(&x, &y)| (x, y)).collect();
        poly.extend(b.x.iter().zip(&b.lo).rev().map(|(&x, &y)| (x, y)));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))
            .map_err(DrawError::from)?;
    }
    let n = p.bands.len();
    for (i, b) in p.bands.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let style = line_style(c, i, n);
        let pts: Vec<(f64, f64)> = b.x.iter().zip(&b.mean).map(|(&x, &y)| (x, y)).collect();
        let series = if i % 2 == 1 {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 9, 5, style))
        } else {
            chart.draw_series(LineSeries::new(pts.clone(), style))
        }
        .map_err(DrawError::from)?;
        series.label(b.label.clone()).legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (20, 0)], style)
                + marker(i, (10, 0), c)
        });
        // Markers only where they stay apart (a curve of few points).
        if pts.len() <= 40 {
            chart
                .draw_series(
                    pts.iter()
                        .map(|&q| EmptyElement::at(q) + marker(i, (0, 0), c)),
                )
                .map_err(DrawError::from)?;
        }
    }
    chart
        .draw_series(
            p.points
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 3, BLACK.mix(0.6).filled())),
        )
        .map_err(DrawError::from)?;
    if let Some(h) = p.hline {
        let red = RGBColor(200, 0, 0);
        let n = 40;
        let segs = (0..n).filter(|i| i % 2 == 0).map(|i| {
            let a = x0 + (x1 - x0) * i as f64 / n as f64;
            let b = x0 + (x1 - x0) * (i + 1) as f64 / n as f64;
            PathElement::new(vec![(a, h), (b, h)], red.stroke_width(2))
        });
        chart.draw_series(segs).map_err(DrawError::from)?;
    }
    if p.bands.iter().any(|b| !b.label.is_empty()) {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(DrawError::from)?;
    }
    Ok(())
}

/// Line `i` of `n`: the first the widest, each later one narrower.
fn line_style(c: RGBColor, i: usize, n: usize) -> ShapeStyle {
    let w = 2 + 2 * (n.saturating_sub(1 + i)).min(3) as u32;
    c.stroke_width(w)
}

/// Marker `i` at `at` (pixels from its anchor): circle, triangle, square,
/// cross, in turn.
fn marker<DB: DrawingBackend>(
    i: usize,
    at: (i32, i32),
    c: RGBColor,
) -> DynElement<'static, DB, (i32, i32)> {
    let s = c.stroke_width(1);
    match i % 4 {
        0 => Circle::new(at, 4, s).into_dyn(),
        1 => TriangleMarker::new(at, 5, s).into_dyn(),
        2 => Rectangle::new([(at.0 - 4, at.1 - 4), (at.0 + 4, at.1 + 4)], s).into_dyn(),
        _ => Cross::new(at, 4, s).into_dyn(),
    }
}

fn draw_heat<DB: DrawingBackend<ErrorType: 'static>>(
    area: &DrawingArea<DB, Shift>,
    h: &Heat,
) -> std::result::Result<(), DrawError> {
    let step = |v: &[f64]| {
        if v.len() > 1 {
            (v[1] - v[0]) / 2.0
        } else {
            0.5
        }
    };
    let (dx, dy) = (step(&h.xs), step(&h.ys));
    let (x0, x1) = (
        h.xs.first().copied().unwrap_or(0.0) - dx,
        h.xs.last().copied().unwrap_or(1.0) + dx,
    );
    let (y0, y1) = (
        h.ys.first().copied().unwrap_or(0.0) - dy,
        h.ys.last().copied().unwrap_or(1.0) + dy,
    );
    // With a log scale the colours and the bar live in log10 units.
    let scaled = |v: f64| {
        if !h.log_scale {
            v
        } else if v > 0.0 {
            v.log10()
        } else {
            f64::NAN
        }
    };
    let (vmin, vmax) = range(h.values.iter().map(|&v| scaled(v)));
    // Log bar: over two decades or more, label the decades only; else three
    // significant digits.
    let decades_only = vmax - vmin >= 2.0;
    let bar_tick = |v: &f64| {
        if !h.log_scale {
            tick(v)
        } else if decades_only {
            if (v - v.round()).abs() < 1e-6 {
                tick(&10f64.powf(v.round()))
            } else {
                String::new()
            }
        } else {
            let x = 10f64.powf(*v);
            let m = 10f64.powf(x.abs().log10().floor() - 2.0);
            tick(&((x / m).round() * m))
        }
    };
    let (main, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(90));
    let mut chart = ChartBuilder::on(&main)
        .caption(&h.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(DrawError::from)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&h.xlabel)
        .y_desc(&h.ylabel)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(DrawError::from)?;
    // A cell without a value (a failed prediction, a cell with no spread on
    // a log scale) is grey: the colour map has no colour for NaN.
    let colour = |v: f64| {
        if v.is_finite() {
            ViridisRGB::get_color_normalized(v.clamp(vmin, vmax), vmin, vmax)
        } else {
            RGBColor(210, 210, 210)
        }
    };
    let ny = h.ys.len();
    chart
        .draw_series(
            h.xs.iter()
                .enumerate()
                .flat_map(|(i, &x)| h.ys.iter().enumerate().map(move |(j, &y)| (i, j, x, y)))
                .map(|(i, j, x, y)| {
                    let v = h.values.get(i * ny + j).map_or(f64::NAN, |&v| scaled(v));
                    Rectangle::new([(x - dx, y - dy), (x + dx, y + dy)], colour(v).filled())
                }),
        )
        .map_err(DrawError::from)?;
    chart
        .draw_series(
            h.points
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 3, WHITE.filled())),
        )
        .map_err(DrawError::from)?;
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(5)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, vmin..vmax)
        .map_err(DrawError::from)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&bar_tick)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(DrawError::from)?;
    let n = 64;
    cb.draw_series((0..n).map(|k| {
        let a = vmin + (vmax - vmin) * k as f64 / n as f64;
        let b = vmin + (vmax - vmin) * (k + 1) as f64 / n as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colour((a + b) / 2.0).filled())
    }))
    .map_err(DrawError::from)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` with `panels` side by side; returns both paths.
pub fn panels(stem: &Path, panels: &[Panel]) -> Result<Vec<PathBuf>> {
    register_font();
    let w = 520 * panels.len().max(1) as u32;
    let h = 400;
    let (svg, png) = (stem.with_extension("svg"), stem.with_extension("png"));
    let mut svg_text = String::new();
    {
        let root = SVGBackend::with_string(&mut svg_text, (w, h)).into_drawing_area();
        draw_all(&root, panels).map_err(plot_err(&svg))?;
        root.present().map_err(|e| plot_err(&svg)(e.into()))?;
    }
    let png_bytes = encode_png(&png, (w, h), |root| draw_all(root, panels))?;
    write_atomic(&svg, svg_text.as_bytes())?;
    write_atomic(&png, &png_bytes)?;
    Ok(vec![svg, png])
}

/// Writes `stem.svg` and `stem.png` with the heatmaps side by side.
pub fn heatmaps(stem: &Path, heats: &[Heat]) -> Result<Vec<PathBuf>> {
    register_font();
    let w = 560 * heats.len().max(1) as u32;
    let h = 440;
    let (svg, png) = (stem.with_extension("svg"), stem.with_extension("png"));
    let mut svg_text = String::new();
    {
        let root = SVGBackend::with_string(&mut svg_text, (w, h)).into_drawing_area();
        draw_heats(&root, heats).map_err(plot_err(&svg))?;
        root.present().map_err(|e| plot_err(&svg)(e.into()))?;
    }
    let png_bytes = encode_png(&png, (w, h), |root| draw_heats(root, heats))?;
    write_atomic(&svg, svg_text.as_bytes())?;
    write_atomic(&png, &png_bytes)?;
    Ok(vec![svg, png])
}

fn draw_all<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> std::result::Result<(), DrawError> {
    root.fill(&WHITE).map_err(DrawError::from)?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p)?;
    }
    Ok(())
}

fn draw_heats<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    heats: &[Heat],
) -> std::result::Result<(), DrawError> {
    root.fill(&WHITE).map_err(DrawError::from)?;
    let areas = root.split_evenly((1, heats.len().max(1)));
    for (a, h) in areas.iter().zip(heats) {
        draw_heat(a, h)?;
    }
    Ok(())
}

/// Draws into an RGB buffer and encodes it as the PNG file `dst`, with the
/// png crate: plotters' own file writer would bring in the image crate, a
/// large part of the first build, for this one format.
fn encode_png<F>(dst: &Path, (w, h): (u32, u32), draw: F) -> Result<Vec<u8>>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), DrawError>,
{
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw(&root).map_err(plot_err(dst))?;
        root.present().map_err(|e| plot_err(dst)(e.into()))?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let io = |e: png::EncodingError| {
            crate::error::io_err("cannot encode plot", dst)(std::io::Error::other(e))
        };
        let mut out = enc.write_header().map_err(io)?;
        out.write_image_data(&buf).map_err(io)?;
        out.finish().map_err(io)?;
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        let cases = [
            (0.0, "0"),
            (2.0, "2"),
            (0.25, "0.25"),
            (-1.5, "-1.5"),
            (1234.5, "1234.5"),
            (798000.0, "7.98e5"),
            (805000.0, "8.05e5"),
            (1e-5, "1e-5"),
            (0.0001234, "1.234e-4"),
        ];
        for (v, want) in cases {
            assert_eq!(tick(&v), want, "{v}");
        }
    }

    #[test]
    fn writes_svg_and_png_with_text() {
        let d = tempfile::tempdir().unwrap();
        let band = Band {
            label: "hetero".into(),
            x: vec![0.0, 1.0, 2.0],
            mean: vec![1.0, 2.0, 1.5],
            lo: vec![0.5, 1.0, 1.0],
            hi: vec![1.5, 3.0, 2.0],
        };
        let p = Panel {
            title: "Reward λ".into(),
            xlabel: "λ".into(),
            ylabel: "y".into(),
            bands: vec![band],
            points: vec![(0.5, 1.2)],
            hline: Some(2.5),
            y_range: None,
            integer_x: false,
        };
        let out = panels(&d.path().join("fig"), &[p.clone(), p]).unwrap();
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        assert!(svg.contains("Reward λ"), "title text in the SVG");
        let png = std::fs::read(&out[1]).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let h = Heat {
            title: "mean".into(),
            xlabel: "a".into(),
            ylabel: "b".into(),
            xs: vec![0.0, 1.0],
            ys: vec![0.0, 1.0, 2.0],
            values: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            points: vec![(0.5, 0.5)],
            log_scale: false,
        };
        let out = heatmaps(&d.path().join("heat"), std::slice::from_ref(&h)).unwrap();
        assert!(out[1].exists());
        // Log scale: five decades; the bar is labelled in values, not logs,
        // and the linear bar's top label (6.x) is gone.
        let labels = |svg: &str| -> Vec<String> {
            svg.split("<text")
                .skip(1)
                .filter_map(|t| t.split_once('>'))
                .map(|(_, rest)| rest.split('<').next().unwrap_or("").trim().to_string())
                .collect()
        };
        let lin = labels(&std::fs::read_to_string(&out[0]).unwrap());
        assert!(lin.iter().any(|l| l == "6"), "linear bar up to 6: {lin:?}");
        assert!(
            !lin.iter().any(|l| l.contains("e-17")),
            "a rounding-error zero: {lin:?}"
        );
        let logh = Heat {
            values: vec![0.01, 0.1, 1.0, 10.0, 100.0, 1000.0],
            log_scale: true,
            ..h
        };
        let out = heatmaps(&d.path().join("logheat"), &[logh]).unwrap();
        let log = labels(&std::fs::read_to_string(&out[0]).unwrap());
        assert!(
            log.iter().any(|l| l == "100") && log.iter().any(|l| l == "0.01"),
            "decade labels: {log:?}"
        );
        assert!(!log.iter().any(|l| l == "6"), "{log:?}");
        let names: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    fn svg_labels(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| t.split_once('>'))
            .map(|(_, rest)| rest.split('<').next().unwrap_or("").trim().to_string())
            .collect()
    }

    #[test]
    fn iteration_ticks_are_whole_and_identical_curves_stay_visible() {
        let d = tempfile::tempdir().unwrap();
        let curve = |label: &str| Band {
            label: label.into(),
            x: vec![1.0, 2.0, 3.0],
            mean: vec![-5.0, -3.0, -2.0],
            lo: vec![-6.0, -4.0, -3.0],
            hi: vec![-4.0, -2.0, -1.0],
        };
        let p = Panel {
            title: "best so far".into(),
            xlabel: "iteration".into(),
            ylabel: "best y".into(),
            bands: vec![curve("first"), curve("second"), curve("third")],
            integer_x: true,
            ..Default::default()
        };
        let out = panels(&d.path().join("ticks"), &[p]).unwrap();
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        let labels = svg_labels(&svg);
        for want in ["1", "2", "3"] {
            assert!(
                labels.iter().any(|l| l == want),
                "no tick {want}: {labels:?}"
            );
        }
        for bad in ["1.5", "2.5", "0.5"] {
            assert!(!labels.iter().any(|l| l == bad), "tick {bad}: {labels:?}");
        }
        // Three identical curves: three line widths, the widest first, so
        // each shows around the next.
        let widths: std::collections::BTreeSet<String> = svg
            .split("stroke-width=\"")
            .skip(1)
            .filter_map(|t| t.split('"').next())
            .map(str::to_string)
            .collect();
        for w in ["6", "4", "2"] {
            assert!(widths.contains(w), "no line of width {w}: {widths:?}");
        }
        let at = |w: &str| svg.find(&format!("stroke-width=\"{w}\"")).unwrap();
        assert!(at("6") < at("4") && at("4") < at("2"), "draw order");
    }

    #[test]
    fn heatmap_cells_without_a_value_are_drawn_not_a_panic() {
        let d = tempfile::tempdir().unwrap();
        let h = Heat {
            title: "spread".into(),
            xs: vec![0.0, 1.0],
            ys: vec![0.0, 1.0, 2.0],
            // NaN, zero and negative cells on a log scale; one value short.
            values: vec![f64::NAN, 0.0, -1.0, 2.0, 20.0],
            log_scale: true,
            ..Default::default()
        };
        let out = heatmaps(&d.path().join("gaps"), &[h]).unwrap();
        assert_eq!(out.len(), 2);
        assert!(std::fs::metadata(&out[1]).unwrap().len() > 0);
    }
}
