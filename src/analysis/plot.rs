//! Line charts as SVG and PNG (plotters), for the evaluation's Fig. 7 and
//! the HTML report. Text in PNGs is drawn with DejaVu Sans compiled into
//! the binary (the `dejavu` crate), so no system font is needed.

use crate::error::{Error, Result};
use image::{ImageBuffer, Rgb};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::Once;

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Colour index into the palette.
    pub colour: usize,
    /// Dashed (drawn as points joined by a thinner line).
    pub dashed: bool,
}

/// A chart: title, axis labels, ranges and curves.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Title.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// x range.
    pub x_range: (f64, f64),
    /// y range.
    pub y_range: (f64, f64),
    /// Curves.
    pub series: Vec<Series>,
}

/// Pixel size of the charts.
pub const SIZE: (u32, u32) = (900, 600);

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

/// Makes the compiled-in DejaVu Sans plotters' "sans-serif" (once).
pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and valid; a failure would only lose the text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// The widest span an axis may have.
const MAX_SPAN: f64 = 1e100;

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::InvalidParameter(format!("plotting failed: {e}"))
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(plot_err)?;
    let (x0, x1) = chart.x_range;
    let (y0, y1) = chart.y_range;
    // Plotters' ticks on a span past f64's range never end (readings
    // timed -1e308 to 1e308): refused.
    for ((a, b), axis) in [((x0, x1), &chart.x_label), ((y0, y1), &chart.y_label)] {
        if !((b - a).is_finite() && (b - a).abs() <= MAX_SPAN) {
            return Err(Error::InvalidParameter(format!(
                "{}: the {axis} axis would span {a:e} to {b:e}, too wide to draw (at most {MAX_SPAN:e})",
                chart.title
            )));
        }
    }
    let mut c = ChartBuilder::on(&root)
        .caption(&chart.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    // Counts (every y a whole number) are labelled as whole numbers, and
    // ticks between them are left blank rather than read "2.5".
    let counts = chart.series.iter().flat_map(|s| &s.points).all(|p| p.1.fract() == 0.0);
    // Other labels with the decimals a tenth of the range needs, so a tick
    // at 0.1 + 0.2 reads 0.3 and not 0.30000000000000004.
    let decimals = (-((y1 - y0).abs().max(1e-12) / 10.0).log10()).ceil().clamp(0.0, 12.0) as usize;
    let y_format = move |v: &f64| {
        if !counts {
            format!("{v:.decimals$}")
        } else if (v - v.round()).abs() < 1e-9 {
            format!("{v:.0}")
        } else {
            String::new()
        }
    };
    c.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .y_label_formatter(&y_format)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(plot_err)?;
    for s in &chart.series {
        let colour = PALETTE[s.colour % PALETTE.len()];
        let style = if s.dashed { colour.stroke_width(1) } else { colour.stroke_width(2) };
        let points = s.points.clone();
        let drawn = c.draw_series(LineSeries::new(points.clone(), style)).map_err(plot_err)?;
        drawn.label(s.label.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        if s.dashed {
            c.draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled()))).map_err(plot_err)?;
        }
    }
    // One curve needs no legend (the title names it); several get one in
    // the corner their points crowd least.
    if chart.series.len() > 1 {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(legend_corner(chart))
            .draw()
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// The corner of the plot whose box (a third of the width, a quarter of the
/// height, about the legend's size) holds the fewest of the curves' points,
/// first of upper left, upper right, lower left, lower right on a tie.
fn legend_corner(chart: &Chart) -> SeriesLabelPosition {
    let (x0, x1) = chart.x_range;
    let (y0, y1) = chart.y_range;
    let unit = |v: f64, lo: f64, hi: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
    let points: Vec<(f64, f64)> = chart.series.iter().flat_map(|s| &s.points).map(|&(x, y)| (unit(x, x0, x1), unit(y, y0, y1))).collect();
    let crowd = |left: bool, upper: bool| {
        points
            .iter()
            .filter(|&&(u, _)| if left { u <= 1.0 / 3.0 } else { u >= 2.0 / 3.0 })
            .filter(|&&(_, v)| if upper { v >= 0.75 } else { v <= 0.25 })
            .count()
    };
    [
        (crowd(true, true), SeriesLabelPosition::UpperLeft),
        (crowd(false, true), SeriesLabelPosition::UpperRight),
        (crowd(true, false), SeriesLabelPosition::LowerLeft),
        (crowd(false, false), SeriesLabelPosition::LowerRight),
    ]
    .into_iter()
    .min_by_key(|(n, _)| *n)
    .map_or(SeriesLabelPosition::UpperLeft, |(_, p)| p)
}

/// The chart as an SVG document.
///
/// # Errors
/// When plotters fails to draw.
pub fn svg(chart: &Chart) -> Result<String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
        draw(root, chart)?;
    }
    Ok(out)
}

/// The chart as an RGB image.
///
/// # Errors
/// When plotters fails to draw.
pub fn rgb(chart: &Chart) -> Result<ImageBuffer<Rgb<u8>, Vec<u8>>> {
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        draw(root, chart)?;
    }
    ImageBuffer::from_raw(SIZE.0, SIZE.1, buf).ok_or_else(|| plot_err("buffer size"))
}

/// Writes `stem.svg` and `stem.png`.
///
/// # Errors
/// When drawing or writing fails.
pub fn save(chart: &Chart, stem: &std::path::Path) -> Result<()> {
    let svg_path = stem.with_extension("svg");
    std::fs::write(&svg_path, svg(chart)?).map_err(|e| Error::io(&svg_path, e))?;
    let png_path = stem.with_extension("png");
    rgb(chart)?.save(&png_path).map_err(|e| Error::Image { path: png_path.clone(), error: e })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            series: vec![
                Series { label: "rising".into(), points: vec![(0.0, 0.0), (1.0, 1.0)], colour: 0, dashed: false },
                Series { label: "falling".into(), points: vec![(0.0, 1.0), (1.0, 0.0)], colour: 1, dashed: true },
            ],
        }
    }

    #[test]
    fn svg_has_every_label_and_curve() {
        let s = svg(&chart()).unwrap();
        assert!(s.starts_with("<svg"));
        assert!(s.contains("rising") && s.contains("falling") && s.contains("test"));
        assert!(s.matches("<polyline").count() >= 2);
    }

    #[test]
    fn the_legend_goes_where_the_curves_are_not() {
        let mut c = chart();
        // Both curves start on the left and rise or fall towards the lower right:
        // the upper right is empty.
        c.series[0].points = vec![(0.0, 0.5), (1.0, 0.0)];
        c.series[1].points = vec![(0.0, 0.9), (0.5, 0.2), (1.0, 0.1)];
        c.series[0].points.extend((0..20).map(|i| (f64::from(i) / 60.0, 0.9)));
        assert!(matches!(legend_corner(&c), SeriesLabelPosition::UpperRight));
        c.series[0].points = vec![(0.9, 0.9), (0.95, 0.95), (0.1, 0.9)];
        c.series[1].points = vec![(0.1, 0.1), (0.9, 0.1)];
        c.series[0].points.push((0.05, 0.95));
        // Upper left has two, upper right two, lower left one, lower right one: the first least.
        assert!(matches!(legend_corner(&c), SeriesLabelPosition::LowerLeft));
    }

    /// The y axis's tick labels of a chart's SVG (the right-aligned texts).
    pub(crate) fn y_labels(svg: &str) -> Vec<String> {
        svg.split("<text")
            .filter(|t| t.contains("text-anchor=\"end\""))
            .filter_map(|t| t.split_once('>').map(|(_, rest)| rest.split("</text>").next().unwrap_or("").trim().to_string()))
            .collect()
    }

    #[test]
    fn a_span_past_f64s_range_is_refused_not_drawn_forever() {
        let mut c = chart();
        c.x_range = (-1e308, 1e308);
        let e = svg(&c).unwrap_err().to_string();
        assert!(e.contains("too wide"), "{e}");
        c.x_range = (0.0, f64::NAN);
        assert!(svg(&c).is_err());
    }

    #[test]
    fn counts_are_labelled_as_whole_numbers() {
        let mut c = chart();
        c.series = vec![Series { label: "bins".into(), points: vec![(0.0, 0.0), (0.5, 25.0), (1.0, 3.0)], colour: 0, dashed: false }];
        c.y_range = (0.0, 27.5);
        let s = svg(&c).unwrap();
        let labels = y_labels(&s);
        assert!(labels.len() >= 3 && labels.iter().all(|l| !l.contains('.')), "{labels:?}");
        assert!(labels.contains(&"25".to_string()) || labels.contains(&"20".to_string()), "{labels:?}");
        // One curve: no legend box with its label.
        assert!(!s.contains("bins"));
        // Non-counts keep their decimals.
        c.y_range = (0.0, 1.0);
        c.series[0].points = vec![(0.0, 0.25), (1.0, 0.75)];
        assert!(y_labels(&svg(&c).unwrap()).iter().any(|l| l.contains('.')));
        // ... as many as the range needs: the ticks of 0 to 1 read 0.3,
        // not 0.30000000000000004.
        let labels = y_labels(&svg(&c).unwrap());
        assert!(labels.iter().all(|l| l.len() <= 3) && labels.contains(&"0.3".to_string()), "{labels:?}");
        c.y_range = (-0.02, 0.02);
        c.series[0].points = vec![(0.0, -0.01), (1.0, 0.01)];
        let labels = y_labels(&svg(&c).unwrap());
        assert!(labels.iter().all(|l| l.trim_start_matches('-').len() <= 5) && labels.len() >= 3, "{labels:?}");
    }

    #[test]
    fn png_draws_the_curves_and_text() {
        let img = rgb(&chart()).unwrap();
        let blue = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
        let orange = img.pixels().filter(|p| p.0 == [255, 127, 14]).count();
        assert!(blue > 500 && orange > 50, "blue {blue} orange {orange}");
        // Text is drawn: dark anti-aliased pixels in the title area.
        let dark = (0..SIZE.0).flat_map(|x| (0..30).map(move |y| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0[0] < 100).count();
        assert!(dark > 20, "title pixels {dark}");
    }
}
