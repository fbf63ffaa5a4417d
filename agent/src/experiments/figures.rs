//! The figures of the results folder, each as SVG and PNG (plotters; text
//! in an embedded subset of DejaVu Sans through ab_glyph, so no system font
//! is needed):
//!
//! - `fig3-<task>`: BC with and without the spurious dims: the oracle
//!   (`bc-plain`, plain task), BC in the training envs and BC in the unseen
//!   env, return against N.
//! - `fig4-<task>`: return in the unseen env against N for every learner
//!   label (the oracle on the plain task), the expert and random lines; on
//!   a panel, the panel mean with the worst panel environment dashed in
//!   the same color.
//! - `strip-<task>` (panel only): one column per learner at the median N
//!   of the task, one dot per panel environment (its mean over seeds),
//!   with the columns' means as bars: the spread that one environment
//!   hides.
//! - `<study>-<task>` for every ablation study (Table 2, Fig. 5): return in
//!   the unseen env against the study's parameter, one line whose points are
//!   the study's variants; the studies over the number of training
//!   environments (plain and entangled observations) have one line per
//!   method (worst environment dashed).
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

use super::aggregate::{self, PanelStat, Point, SeriesKey};
use super::plan::{ENTANGLED_STUDY, TRAIN_ENVS_STUDY};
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
    /// A companion drawn dashed in the same color without a band (the
    /// worst panel environment's mean over seeds); empty for none.
    pub worst: Vec<Point>,
}

impl Line {
    /// A line without a companion.
    pub fn new(label: impl Into<String>, points: Vec<Point>) -> Self {
        Self {
            label: label.into(),
            points,
            worst: Vec::new(),
        }
    }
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
        .chain(plot.lines.iter().flat_map(|l| l.worst.iter().map(|p| p.mean)))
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
        if !line.worst.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(
                    line.worst.iter().map(|p| (ax(p.x), p.mean)),
                    6,
                    4,
                    color.stroke_width(1),
                ))
                .map_err(err)?;
        }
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
/// "std", "runs"}]}]`, with `"worst"` points where a line has them), put
/// into the SVG as its `<metadata>` so a figure says which numbers it
/// shows.
fn series_json(plot: &Plot) -> serde_json::Value {
    let series: Vec<serde_json::Value> = plot
        .lines
        .iter()
        .map(|l| {
            let points: Vec<serde_json::Value> = l
                .points
                .iter()
                .map(|p| serde_json::json!({"x": p.x, "mean": p.mean, "std": p.std, "runs": p.runs}))
                .collect();
            let worst: Vec<serde_json::Value> = l
                .worst
                .iter()
                .map(|p| serde_json::json!({"x": p.x, "mean": p.mean, "std": p.std, "runs": p.runs}))
                .collect();
            if worst.is_empty() {
                serde_json::json!({"label": l.label, "points": points})
            } else {
                serde_json::json!({"label": l.label, "points": points, "worst": worst})
            }
        })
        .collect();
    serde_json::Value::Array(series)
}

/// `svg` with `metadata` inserted as its `<metadata id="ibc-series">`.
fn with_metadata(svg: &str, metadata: &serde_json::Value) -> Result<String, ReproduceError> {
    let json = serde_json::to_string(metadata).map_err(|e| ReproduceError::Output(e.to_string()))?;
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
    let files = write_both(
        dir,
        stem,
        &series_json(plot),
        |root| draw(root, plot),
        |root| draw(root, plot),
    )?;
    Ok(Figure {
        stem: stem.to_string(),
        title: plot.title.clone(),
        files,
        lines: plot.lines.clone(),
    })
}

/// The drawing area of one backend.
type Area<'a, DB> = DrawingArea<DB, Shift>;

/// Draws a figure with `svg` and `png` (the same drawing on each backend)
/// into `<dir>/<stem>.svg`, with `metadata` as its `<metadata>`, and
/// `<dir>/<stem>.png`; returns the two paths.
fn write_both(
    dir: &Path,
    stem: &str,
    metadata: &serde_json::Value,
    svg_draw: impl FnOnce(&Area<'_, SVGBackend<'_>>) -> Result<(), String>,
    png_draw: impl FnOnce(&Area<'_, BitMapBackend<'_>>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, ReproduceError> {
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|source| ReproduceError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let fail = |what: &str, e: String| ReproduceError::Output(format!("{stem}.{what}: {e}"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        svg_draw(&root).map_err(|e| fail("svg", e))?;
    }
    let svg = with_metadata(&svg, metadata)?;
    let svg_path = dir.join(format!("{stem}.svg"));
    crate::jsonfile::save_text(&svg_path, &svg).map_err(|source| ReproduceError::Io {
        path: svg_path.clone(),
        source,
    })?;
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        png_draw(&root).map_err(|e| fail("png", e))?;
    }
    let png_path = dir.join(format!("{stem}.png"));
    write_png(&png_path, &rgb, SIZE)?;
    Ok(vec![svg_path, png_path])
}

/// The main runs (x = N) of `label` on `task`, scored in `role`.
fn line(records: &[JobRecord], task: Task, label: &str, role: EnvRole, name: String) -> Line {
    Line::new(
        name,
        aggregate::series(
            records,
            &SeriesKey {
                task,
                label,
                role,
                study: None,
            },
        ),
    )
}

/// [`line`] of the unseen role with the worst panel environment as its
/// dashed companion.
fn panel_line(records: &[JobRecord], task: Task, label: &str, name: String) -> Line {
    let key = SeriesKey {
        task,
        label,
        role: EnvRole::Unseen,
        study: None,
    };
    Line {
        worst: aggregate::panel_series(records, &key, PanelStat::Worst, None),
        ..line(records, task, label, EnvRole::Unseen, name)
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
        let panel = aggregate::is_panel(records, task);
        let fig4: Vec<Line> = aggregate::main_labels(records, task)
            .iter()
            .map(|label| match (label == ORACLE, panel) {
                (true, _) => line(records, task, label, EnvRole::Plain, format!("{label} (plain task)")),
                (false, true) => panel_line(records, task, label, label.clone()),
                (false, false) => line(records, task, label, EnvRole::Unseen, label.clone()),
            })
            .filter(|l| !l.points.is_empty())
            .collect();
        let fig4_title = if panel {
            "mean return over the panel (dashed: worst env)"
        } else {
            "return in the unseen environment"
        };
        add(format!("fig4-{name}"), fig4_title.into(), fig4, "no learner runs");
        let studies = aggregate::studies(records, task);
        if studies.is_empty() && panel {
            notes.push(format!(
                "train-envs ({name}): skipped, the sweep has no runs of the study over the number of training environments for this task (CartPole and Acrobot, with BC or IBC among the methods)"
            ));
        } else if studies.is_empty() {
            notes.push(format!(
                "Table 2 / Fig. 5 ({name}): skipped, the sweep has no ablation jobs for this task (the paper's ablations are on CartPole and need IBC among the methods)"
            ));
        }
        for (study, parameter) in studies {
            let lines = if study == TRAIN_ENVS_STUDY || study == ENTANGLED_STUDY {
                // One line per method (the labels' prefix), over K.
                lines_over_k(records, task, &study)
            } else {
                // One line over the parameter (the variants are its points;
                // their labels are in summary.md's table).
                vec![Line::new(
                    "IBC, unseen env",
                    aggregate::study_series(records, task, &study, EnvRole::Unseen),
                )]
            };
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

/// The lines of a study over the number of training environments
/// (`study`: [`TRAIN_ENVS_STUDY`] or [`ENTANGLED_STUDY`]): one per method
/// (the part of the variants' labels before `/`), each over K, with the
/// worst panel environment dashed.
fn lines_over_k(records: &[JobRecord], task: Task, study: &str) -> Vec<Line> {
    let mut methods: Vec<&str> = Vec::new();
    for label in aggregate::study_labels(records, task, study) {
        let method = label.split('/').next().unwrap_or(label);
        if !methods.contains(&method) {
            methods.push(method);
        }
    }
    methods
        .into_iter()
        .map(|method| {
            let prefix = format!("{method}/");
            let of_method: Vec<JobRecord> = records
                .iter()
                .filter(|r| r.job.label.starts_with(&prefix))
                .cloned()
                .collect();
            let points = aggregate::study_series(&of_method, task, study, EnvRole::Unseen);
            let worst = aggregate::study_panel_series(&of_method, task, study, PanelStat::Worst);
            Line {
                worst,
                ..Line::new(method, points)
            }
        })
        .collect()
}

/// The strip plots of `records`: per task scored on a panel, one column
/// per learner label (the oracle aside) at the median N of the task's
/// main runs, one dot per panel environment (its mean over seeds).
pub fn strip_plots(records: &[JobRecord]) -> Vec<(String, StripPlot)> {
    let mut out = Vec::new();
    for task in aggregate::tasks_of(records) {
        if !aggregate::is_panel(records, task) {
            continue;
        }
        let ns = aggregate::main_counts(records, task);
        let Some(&n) = ns.get(ns.len() / 2) else {
            continue;
        };
        let columns: Vec<(String, Vec<(u32, f64)>)> = aggregate::main_labels(records, task)
            .into_iter()
            .filter(|l| l != ORACLE)
            .map(|l| {
                let dots = aggregate::per_env_means(records, task, &l, n);
                (l, dots)
            })
            .filter(|(_, dots)| !dots.is_empty())
            .collect();
        if columns.is_empty() {
            continue;
        }
        out.push((
            format!("strip-{}", crate::tasks::info(task).name),
            StripPlot {
                title: format!("{}: each panel environment at N = {n} (mean over seeds)", task.id()),
                columns,
                hlines: reference_lines(records, task),
            },
        ));
    }
    out
}

/// A strip plot: one column per method, one dot per panel environment.
#[derive(Debug, Clone, PartialEq)]
pub struct StripPlot {
    /// Caption.
    pub title: String,
    /// Per column, its name and its dots (environment index, return).
    pub columns: Vec<(String, Vec<(u32, f64)>)>,
    /// Horizontal reference lines (label, y).
    pub hlines: Vec<(String, f64)>,
}

/// Where a dot of environment `e` goes across its column: a fixed spread
/// in (-0.25, 0.25) by the golden ratio, so dots at equal returns do not
/// hide each other and every figure places them alike.
fn jitter(e: u32) -> f64 {
    ((f64::from(e) * 0.618_033_988_75).fract() - 0.5) * 0.5
}

fn draw_strip<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &StripPlot) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let ys = plot
        .columns
        .iter()
        .flat_map(|(_, dots)| dots.iter().map(|d| d.1))
        .chain(plot.hlines.iter().map(|h| h.1));
    let (mut y0, mut y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.05).max(1.0);
    let n = plot.columns.len();
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, (FAMILY, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), (y0 - pad)..(y1 + pad))
        .map_err(err)?;
    let names: Vec<String> = plot.columns.iter().map(|c| c.0.clone()).collect();
    let name_at = |v: &f64| {
        let r = v.round();
        if (v - r).abs() < 1e-6 && r >= 0.0 {
            names.get(r as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_labels(n.max(1))
        .x_label_formatter(&name_at)
        .disable_x_mesh()
        .y_desc("return")
        .label_style((FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (i, (label, y)) in plot.hlines.iter().enumerate() {
        let color = if i == 0 { BLACK } else { RGBColor(128, 128, 128) };
        chart
            .draw_series(LineSeries::new(
                [(-0.5, *y), (n as f64 - 0.5, *y)],
                color.stroke_width(1),
            ))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(1)));
    }
    for (c, (_, dots)) in plot.columns.iter().enumerate() {
        let color = COLORS[c % COLORS.len()];
        let x = c as f64;
        chart
            .draw_series(
                dots.iter()
                    .map(|&(e, y)| Circle::new((x + jitter(e), y), 4, color.mix(0.8).filled())),
            )
            .map_err(err)?;
        let mean = dots.iter().map(|d| d.1).sum::<f64>() / dots.len().max(1) as f64;
        chart
            .draw_series(LineSeries::new(
                [(x - 0.35, mean), (x + 0.35, mean)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
    }
    if !plot.hlines.is_empty() {
        chart
            .configure_series_labels()
            .label_font((FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Writes a strip plot as `<dir>/<stem>.svg` (its dots as JSON metadata:
/// `[{"label", "dots": [{"env_index", "mean"}]}]`) and `<dir>/<stem>.png`.
pub fn render_strip(dir: &Path, stem: &str, plot: &StripPlot) -> Result<Figure, ReproduceError> {
    let columns: Vec<serde_json::Value> = plot
        .columns
        .iter()
        .map(|(label, dots)| {
            let dots: Vec<serde_json::Value> = dots
                .iter()
                .map(|&(e, y)| serde_json::json!({"env_index": e, "mean": y}))
                .collect();
            serde_json::json!({"label": label, "dots": dots})
        })
        .collect();
    let files = write_both(
        dir,
        stem,
        &serde_json::Value::Array(columns),
        |root| draw_strip(root, plot),
        |root| draw_strip(root, plot),
    )?;
    Ok(Figure {
        stem: stem.to_string(),
        title: plot.title.clone(),
        files,
        lines: Vec::new(),
    })
}

/// Draws every figure of [`plots`] and [`strip_plots`] into `dir`.
pub fn draw_all(dir: &Path, records: &[JobRecord]) -> Result<(Vec<Figure>, Vec<String>), ReproduceError> {
    let (plots, notes) = plots(records);
    let mut figures = plots
        .iter()
        .map(|(stem, plot)| render(dir, stem, plot))
        .collect::<Result<Vec<_>, _>>()?;
    for (stem, strip) in strip_plots(records) {
        figures.push(render_strip(dir, &stem, &strip)?);
    }
    Ok((figures, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(y: f64, xs: &[f64]) -> Line {
        Line::new(
            format!("at {y}"),
            xs.iter()
                .map(|&x| Point {
                    x,
                    mean: y,
                    std: 1.0,
                    runs: 2,
                })
                .collect(),
        )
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
