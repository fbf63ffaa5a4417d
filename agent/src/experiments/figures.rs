//! The figures of the results folder, each as SVG and PNG (plotters; text
//! in an embedded subset of DejaVu Sans through ab_glyph, so no system font
//! is needed):
//!
//! - `fig3-<task>`: BC with and without the spurious dims: the oracle
//!   (`bc-plain`, plain task), BC in the training envs and BC in the unseen
//!   env, return against N.
//! - `fig4-<task>`: return in the unseen env against N for every learner
//!   label (the oracle on the plain task), the expert and random lines.
//! - `<study>-<task>` for every ablation study (Table 2, Fig. 5): return in
//!   the unseen env against the study's parameter, one line whose points are
//!   the study's variants.
//!
//! Every line is a series of [`aggregate::series`]: the mean over seeds with a
//! band of ± one standard deviation over seeds; the lines are labeled with
//! the series name in the legend. The N axis of Fig. 3 and 4 is on a log2
//! scale when the counts span a factor of 16 or more ([`XScale`]).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ibc_envs::Task;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::aggregate::{self, Point, SeriesKey};
use super::{EnvRole, JobPolicy, JobRecord, ReproduceError};

/// The font of the figures: DejaVu Sans reduced to ASCII (see
/// `DejaVuSans-LICENSE.txt` beside it).
const FONT: &[u8] = include_bytes!("DejaVuSans-ascii.ttf");
/// The font family name the figures ask for.
const FAMILY: &str = "sans-serif";
/// Pixel size of every figure.
const SIZE: (u32, u32) = (800, 520);

/// One line of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// The legend entry.
    pub label: String,
    /// The points, sorted by x.
    pub points: Vec<Point>,
}

/// How the x axis maps its values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XScale {
    /// x as it is.
    Linear,
    /// log2(x), labeled at the powers of two; for positive x only.
    Log2,
}

impl XScale {
    /// The scale for the N axis of `lines`: log2 when every x is at least 1
    /// and they span a factor of 16 or more (LunarLander's 2..128 would
    /// otherwise crowd its small N into the left edge), else linear.
    pub fn for_counts(lines: &[Line]) -> XScale {
        let xs = lines.iter().flat_map(|l| l.points.iter().map(|p| p.x));
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        if lo >= 1.0 && hi.is_finite() && hi >= 16.0 * lo {
            XScale::Log2
        } else {
            XScale::Linear
        }
    }

    /// Where `x` goes on the axis.
    fn axis(self, x: f64) -> f64 {
        match self {
            XScale::Linear => x,
            XScale::Log2 => x.log2(),
        }
    }
}

/// One figure's content.
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    /// Caption.
    pub title: String,
    /// x-axis description.
    pub x_desc: String,
    /// How the x axis maps the points' x.
    pub x_scale: XScale,
    /// Lines with a ± std band.
    pub lines: Vec<Line>,
    /// Horizontal reference lines (label, y).
    pub hlines: Vec<(String, f64)>,
}

/// A figure as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem (`fig4-cartpole`).
    pub stem: String,
    /// Caption.
    pub title: String,
    /// The SVG and PNG files.
    pub files: Vec<PathBuf>,
    /// The lines drawn.
    pub lines: Vec<Line>,
}

fn register_font() -> Result<(), ReproduceError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ReproduceError::Output("the embedded font does not load".into()))
    }
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The plotted range, x in axis units (see [`XScale`]).
fn bounds(plot: &Plot) -> (f64, f64, f64, f64) {
    let xs = plot
        .lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| plot.x_scale.axis(p.x)));
    let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let ys = plot
        .lines
        .iter()
        .flat_map(|l| l.points.iter().flat_map(|p| [p.mean - p.std, p.mean + p.std]))
        .chain(plot.hlines.iter().map(|h| h.1));
    let (mut y0, mut y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if x1 - x0 < 1e-9 {
        (x0, x1) = (x0 - 1.0, x1 + 1.0);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.05).max(1.0);
    (x0, x1, y0 - pad, y1 + pad)
}

/// Where the legend goes: the right-hand third (top, middle or bottom) with
/// the fewest means, band edges and reference lines in the right half of the
/// plot, so it covers the least data (ties go to the bottom, then the top).
fn legend_corner(plot: &Plot) -> SeriesLabelPosition {
    let (x0, x1, y0, y1) = bounds(plot);
    let x_mid = (x0 + x1) / 2.0;
    let mut counts = [0usize; 3]; // bottom, middle, top
    let right = plot
        .lines
        .iter()
        .flat_map(|l| l.points.iter())
        .filter(|p| plot.x_scale.axis(p.x) >= x_mid)
        .flat_map(|p| [p.mean - p.std, p.mean, p.mean + p.std])
        .chain(plot.hlines.iter().map(|h| h.1));
    for y in right {
        let third = ((y - y0) / (y1 - y0) * 3.0).floor().clamp(0.0, 2.0) as usize;
        counts[third] += 1;
    }
    let [bottom, middle, top] = counts;
    if bottom <= middle && bottom <= top {
        SeriesLabelPosition::LowerRight
    } else if top <= middle {
        SeriesLabelPosition::UpperRight
    } else {
        SeriesLabelPosition::MiddleRight
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &Plot) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (x0, x1, y0, y1) = bounds(plot);
    let scale = plot.x_scale;
    let ax = |x: f64| scale.axis(x);
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    // On a log2 axis, one label per whole power of two in range, printed as
    // the count itself.
    let log2_label = |v: &f64| {
        let r = v.round();
        if (v - r).abs() < 1e-6 {
            format!("{}", 2f64.powf(r))
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(plot.x_desc.as_str())
        .y_desc("return")
        .label_style((FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235));
    if scale == XScale::Log2 {
        mesh.x_labels((x1 - x0).floor() as usize + 1)
            .x_label_formatter(&log2_label);
    }
    mesh.draw().map_err(err)?;
    for (i, line) in plot.lines.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let upper = line.points.iter().map(|p| (ax(p.x), p.mean + p.std));
        let lower = line.points.iter().rev().map(|p| (ax(p.x), p.mean - p.std));
        chart
            .draw_series(std::iter::once(Polygon::new(
                upper.chain(lower).collect::<Vec<_>>(),
                color.mix(0.18).filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                line.points.iter().map(|p| (ax(p.x), p.mean)),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(line.label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
        chart
            .draw_series(
                line.points
                    .iter()
                    .map(|p| Circle::new((ax(p.x), p.mean), 3, color.filled())),
            )
            .map_err(err)?;
    }
    for (i, (label, y)) in plot.hlines.iter().enumerate() {
        let color = if i == 0 { BLACK } else { RGBColor(128, 128, 128) };
        chart
            .draw_series(LineSeries::new([(x0, *y), (x1, *y)], color.stroke_width(1)))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(legend_corner(plot))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// The series of `plot` as JSON (`[{"label", "points": [{"x", "mean",
/// "std", "runs"}]}]`), put into the SVG as its `<metadata>` so a figure
/// says which numbers it shows.
fn with_metadata(svg: &str, plot: &Plot) -> Result<String, ReproduceError> {
    let series: Vec<serde_json::Value> = plot
        .lines
        .iter()
        .map(|l| {
            let points: Vec<serde_json::Value> = l
                .points
                .iter()
                .map(|p| serde_json::json!({"x": p.x, "mean": p.mean, "std": p.std, "runs": p.runs}))
                .collect();
            serde_json::json!({"label": l.label, "points": points})
        })
        .collect();
    let json = serde_json::to_string(&series).map_err(|e| ReproduceError::Output(e.to_string()))?;
    // A CDATA section holds the JSON verbatim; a "]]>" inside a label is
    // split across two sections.
    let json = json.replace("]]>", "]]]]><![CDATA[>");
    let meta = format!("<metadata id=\"ibc-series\"><![CDATA[{json}]]></metadata>");
    let Some(end) = svg.find('>') else {
        return Err(ReproduceError::Output(
            "plotters wrote an SVG without a root element".into(),
        ));
    };
    // After the root <svg ...> tag (the first '>' ends the XML header or
    // the root tag; plotters writes no XML header).
    Ok(format!("{}{meta}{}", &svg[..=end], &svg[end + 1..]))
}

fn write_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> Result<(), ReproduceError> {
    let io = |source| ReproduceError::Io {
        path: path.to_path_buf(),
        source,
    };
    crate::atomic::write_atomic(path, |w_out| {
        let mut encoder = png::Encoder::new(w_out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer.write_image_data(rgb).map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
    .map_err(io)
}

/// Writes `plot` as `<dir>/<stem>.svg` and `<dir>/<stem>.png`.
pub fn render(dir: &Path, stem: &str, plot: &Plot) -> Result<Figure, ReproduceError> {
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|source| ReproduceError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let fail = |what: &str, e: String| ReproduceError::Output(format!("{stem}.{what}: {e}"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, plot).map_err(|e| fail("svg", e))?;
    }
    let svg = with_metadata(&svg, plot)?;
    let svg_path = dir.join(format!("{stem}.svg"));
    crate::jsonfile::save_text(&svg_path, &svg).map_err(|source| ReproduceError::Io {
        path: svg_path.clone(),
        source,
    })?;
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(&root, plot).map_err(|e| fail("png", e))?;
    }
    let png_path = dir.join(format!("{stem}.png"));
    write_png(&png_path, &rgb, SIZE)?;
    Ok(Figure {
        stem: stem.to_string(),
        title: plot.title.clone(),
        files: vec![svg_path, png_path],
        lines: plot.lines.clone(),
    })
}

/// The main runs (x = N) of `label` on `task`, scored in `role`.
fn line(records: &[JobRecord], task: Task, label: &str, role: EnvRole, name: String) -> Line {
    Line {
        label: name,
        points: aggregate::series(
            records,
            &SeriesKey {
                task,
                label,
                role,
                study: None,
            },
        ),
    }
}

fn reference_lines(records: &[JobRecord], task: Task) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    if let Some(e) = aggregate::reference(records, task, &JobPolicy::Expert) {
        out.push(("expert".to_string(), e));
    }
    if let Some(r) = aggregate::reference(records, task, &JobPolicy::Random) {
        out.push(("random".to_string(), r));
    }
    out
}

/// The label of the oracle series.
pub const ORACLE: &str = "bc-plain";
/// The label of plain BC.
pub const BC: &str = "bc";

/// The figures `records` support, in `dir`; the second list says which
/// figures were skipped and why.
pub fn plots(records: &[JobRecord]) -> (Vec<(String, Plot)>, Vec<String>) {
    let mut plots = Vec::new();
    let mut notes = Vec::new();
    for task in aggregate::tasks_of(records) {
        let name = crate::tasks::info(task).name;
        let fig3: Vec<Line> = [
            line(records, task, ORACLE, EnvRole::Plain, "BC, plain task (oracle)".into()),
            line(records, task, BC, EnvRole::Training, "BC, training envs".into()),
            line(records, task, BC, EnvRole::Unseen, "BC, unseen env".into()),
        ]
        .into_iter()
        .filter(|l| !l.points.is_empty())
        .collect();
        let mut add = |stem: String, title: String, lines: Vec<Line>, empty: &str| {
            if lines.is_empty() {
                notes.push(format!("{stem}: skipped, {empty}"));
            } else {
                let x_scale = XScale::for_counts(&lines);
                let x_desc = match x_scale {
                    XScale::Linear => "trajectories per environment (N)",
                    XScale::Log2 => "trajectories per environment (N, log scale)",
                };
                let plot = Plot {
                    title: format!("{}: {title}", task.id()),
                    x_desc: x_desc.into(),
                    x_scale,
                    lines,
                    hlines: reference_lines(records, task),
                };
                plots.push((stem, plot));
            }
        };
        add(
            format!("fig3-{name}"),
            "BC with and without the spurious dims".into(),
            fig3,
            "no bc or bc-plain runs",
        );
        let fig4: Vec<Line> = aggregate::main_labels(records, task)
            .iter()
            .map(|label| {
                let (role, shown) = if label == ORACLE {
                    (EnvRole::Plain, format!("{label} (plain task)"))
                } else {
                    (EnvRole::Unseen, label.clone())
                };
                line(records, task, label, role, shown)
            })
            .filter(|l| !l.points.is_empty())
            .collect();
        add(
            format!("fig4-{name}"),
            "return in the unseen environment".into(),
            fig4,
            "no learner runs",
        );
        let studies = aggregate::studies(records, task);
        if studies.is_empty() {
            notes.push(format!(
                "Table 2 / Fig. 5 ({name}): skipped, the sweep has no ablation jobs for this task (the paper's ablations are on CartPole and need IBC among the methods)"
            ));
        }
        for (study, parameter) in studies {
            // One line over the parameter (the variants are its points; their
            // labels are in summary.md's table).
            let lines = vec![Line {
                label: "IBC, unseen env".into(),
                points: aggregate::study_series(records, task, &study, EnvRole::Unseen),
            }];
            plots.push((
                format!("{study}-{name}"),
                Plot {
                    title: format!("{}: {study}", task.id()),
                    x_desc: parameter,
                    x_scale: XScale::Linear,
                    lines,
                    hlines: reference_lines(records, task),
                },
            ));
        }
    }
    (plots, notes)
}

/// Draws every figure of [`plots`] into `dir`.
pub fn draw_all(dir: &Path, records: &[JobRecord]) -> Result<(Vec<Figure>, Vec<String>), ReproduceError> {
    let (plots, notes) = plots(records);
    let figures = plots
        .iter()
        .map(|(stem, plot)| render(dir, stem, plot))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((figures, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(y: f64, xs: &[f64]) -> Line {
        Line {
            label: format!("at {y}"),
            points: xs
                .iter()
                .map(|&x| Point {
                    x,
                    mean: y,
                    std: 1.0,
                    runs: 2,
                })
                .collect(),
        }
    }

    #[test]
    fn legend_goes_to_the_emptier_corner() {
        let xs = [1.0, 5.0, 20.0];
        let plot = |lines: Vec<Line>| Plot {
            title: String::new(),
            x_desc: String::new(),
            x_scale: XScale::Linear,
            lines,
            hlines: vec![("expert".into(), 500.0), ("random".into(), 20.0)],
        };
        // Lines near the expert and near random: the middle is free.
        let both = plot(vec![flat(10.0, &xs), flat(30.0, &xs), flat(490.0, &xs)]);
        assert_eq!(legend_corner(&both), SeriesLabelPosition::MiddleRight);
        // Lines in the middle and at the top: the bottom is free (the random
        // line alone is there).
        let high = plot(vec![flat(480.0, &xs), flat(250.0, &xs)]);
        assert_eq!(legend_corner(&high), SeriesLabelPosition::LowerRight);
        // Lines at the bottom and in the middle: the top is free but for the
        // expert line.
        let low = plot(vec![flat(10.0, &xs), flat(250.0, &xs), flat(260.0, &xs)]);
        assert_eq!(legend_corner(&low), SeriesLabelPosition::UpperRight);
    }

    #[test]
    fn wide_counts_get_a_log2_axis_labeled_at_powers_of_two() {
        let lander = [2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0];
        assert_eq!(XScale::for_counts(&[flat(1.0, &lander)]), XScale::Log2);
        assert_eq!(XScale::for_counts(&[flat(1.0, &[1.0, 5.0, 10.0])]), XScale::Linear);
        assert_eq!(XScale::for_counts(&[flat(1.0, &[0.5, 64.0])]), XScale::Linear);
        assert_eq!(XScale::for_counts(&[]), XScale::Linear);
        let plot = Plot {
            title: "t".into(),
            x_desc: "N".into(),
            x_scale: XScale::Log2,
            lines: vec![flat(100.0, &lander)],
            hlines: vec![("expert".into(), 250.0)],
        };
        assert_eq!(bounds(&plot).0, 1.0);
        assert_eq!(bounds(&plot).1, 7.0);
        let dir = std::env::temp_dir().join(format!("ibc-fig-log2-{}", std::process::id()));
        let figure = render(&dir, "log2", &plot).unwrap();
        let svg = std::fs::read_to_string(&figure.files[0]).unwrap();
        // Tick labels are SVG text elements; the x ticks share one row (one
        // y attribute): exactly the powers of two from 2 to 128.
        let texts: Vec<(&str, &str)> = svg
            .split("<text")
            .skip(1)
            .filter_map(|t| {
                t.split_once('>')
                    .and_then(|(attrs, rest)| Some((attrs, rest.split_once("</text>")?.0)))
            })
            .map(|(attrs, inner)| (attrs.split(" dy=").next().unwrap_or(attrs), inner.trim()))
            .collect();
        let row = texts.iter().find(|t| t.1 == "2").expect("a tick label 2").0;
        let row_y = row.split(" y=").nth(1).unwrap();
        let ticks: Vec<&str> = texts
            .iter()
            .filter(|t| t.0.split(" y=").nth(1) == Some(row_y))
            .map(|t| t.1)
            .collect();
        assert_eq!(ticks, ["2", "4", "8", "16", "32", "64", "128"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
