//! The paper's figures (model.md section 7) from one or more stores, each as SVG and PNG.
//!
//! Every figure is a plain struct of the numbers it shows (prepared with [`super::stats`]) and a
//! `draw` that works on any plotters backend, so the SVG and the PNG are the same drawing. Text
//! uses DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`, licence beside it) and
//! registered with plotters' `ab_glyph` renderer: PNGs render without fontconfig or system
//! fonts; SVGs name the family `sans-serif` and let the viewer pick the face.
//!
//! Stores of both samplings (model.md section 6) can be reported together. Fig 2 and 7a-b are
//! drawn from the random stores (minima drawn from random starts, `minima.sample` set), Fig 5a
//! overlays random and hydra stores, and the network pictures (Fig 4, 8) and Fig 7c-f, which are
//! about a network grown from one start, are drawn for hydra stores only. Figures the stores
//! given have no data for (Fig 2 and 7a-b without a random store) or that compare runs (Fig 6)
//! come back as [`MissingFigure`]s naming the run that would produce them.

use super::layout::{self, ColourScale, RingNode};
use super::stats::{self, Histogram};
use super::{Network, ReportError, Result};
use plotters::coord::Shift;
use plotters::element::{DashedPathElement, DottedPathElement};
use plotters::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::path::Path;

/// The family every text element uses (the embedded font is registered under it).
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Register the embedded font with plotters (once per process).
pub fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok =
        *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ReportError::Font)
    }
}

/// A figure drawn: its files (relative to the report directory) and what it shows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FigureEntry {
    /// Stable id, e.g. `fig05a` or `fig04-s1` (the `-sK` of a per-store figure names the store).
    pub id: String,
    /// The paper's figure it corresponds to, e.g. "Fig 5a".
    pub paper: String,
    pub title: String,
    /// What was plotted, and how many points.
    pub caption: String,
    /// Points (or nodes, or values) plotted.
    pub points: usize,
    /// 1-based index of the store for a per-store figure; `None` when it overlays all stores.
    pub store: Option<usize>,
    /// What part of the paper's figure is missing, if any, and what would provide it.
    pub note: Option<String>,
    pub svg: String,
    pub png: String,
}

/// A figure of the paper the stores have no data for.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MissingFigure {
    pub id: String,
    pub paper: String,
    pub title: String,
    /// Why it cannot be drawn.
    pub reason: String,
    /// The job or run that would produce the data.
    pub produce: String,
    pub store: Option<usize>,
}

// ---------------------------------------------------------------------------------------------
// Drawing primitives shared by the figures.

/// plotters errors carry the backend's error type; figures report them as text.
trait OrDraw<T> {
    fn d(self) -> std::result::Result<T, String>;
}

impl<T, E: std::fmt::Display> OrDraw<T> for std::result::Result<T, E> {
    fn d(self) -> std::result::Result<T, String> {
        self.map_err(|e| e.to_string())
    }
}

type Drawn = std::result::Result<(), String>;

/// Something drawn the same way on the SVG and the bitmap backend.
trait Plot {
    fn size(&self) -> (u32, u32) {
        (900, 620)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn;
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn palette(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

fn rgb(c: (u8, u8, u8)) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

const GRID: RGBColor = RGBColor(236, 236, 236);

/// The range spanned by the finite values, padded by `pad` of its width on each side (a
/// degenerate range is widened to 1, an empty one is [0, 1]).
fn span(values: impl IntoIterator<Item = f64>, pad: f64) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        return 0.0..1.0;
    }
    if hi - lo < 1e-12 * lo.abs().max(1.0) {
        return lo - 0.5..hi + 0.5;
    }
    let w = hi - lo;
    lo - pad * w..hi + pad * w
}

/// Tick labels for an axis spanning `range`: as many decimals as the tick step needs (about 10
/// ticks), and no "-0".
fn tick_format(range: &Range<f64>) -> impl Fn(&f64) -> String {
    let step = (range.end - range.start).abs() / 10.0;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        1
    };
    let tiny = 1e-9 * step.max(f64::MIN_POSITIVE);
    move |v: &f64| {
        let v = if v.abs() < tiny { 0.0 } else { *v };
        let t = format!("{v:.decimals$}");
        if t.starts_with('-') && t[1..].chars().all(|c| c == '0' || c == '.') {
            t[1..].to_string()
        } else {
            t
        }
    }
}

/// The corner of the plot with the fewest points near it, for the legend box.
fn emptiest_corner(points: &[(f64, f64)], x: &Range<f64>, y: &Range<f64>) -> SeriesLabelPosition {
    let (w, h) = (x.end - x.start, y.end - y.start);
    let near = |left: bool, top: bool| {
        points
            .iter()
            .filter(|(px, py)| {
                let fx = (px - x.start) / w;
                let fy = (py - y.start) / h;
                let in_x = if left { fx < 0.4 } else { fx > 0.6 };
                let in_y = if top { fy > 0.7 } else { fy < 0.3 };
                in_x && in_y
            })
            .count()
    };
    let corners = [
        (near(true, true), SeriesLabelPosition::UpperLeft),
        (near(false, true), SeriesLabelPosition::UpperRight),
        (near(true, false), SeriesLabelPosition::LowerLeft),
        (near(false, false), SeriesLabelPosition::LowerRight),
    ];
    corners
        .into_iter()
        .min_by_key(|(n, _)| *n)
        .map(|(_, p)| p)
        .unwrap_or(SeriesLabelPosition::UpperLeft)
}

/// Render `plot` to `dir/stem.svg` and `dir/stem.png`; returns the two file names relative to the
/// report directory (`figures/...`).
fn render(plot: &impl Plot, dir: &Path, stem: &str) -> Result<(String, String)> {
    register_font()?;
    let size = plot.size();
    let fail = |message: String| ReportError::Draw {
        figure: stem.to_string(),
        message,
    };
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        root.fill(&WHITE).d().map_err(fail)?;
        plot.draw(&root).map_err(fail)?;
        root.present().d().map_err(fail)?;
    }
    let png = dir.join(format!("{stem}.png"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).d().map_err(fail)?;
        plot.draw(&root).map_err(fail)?;
        root.present().d().map_err(fail)?;
    }
    Ok((format!("figures/{stem}.svg"), format!("figures/{stem}.png")))
}

/// A message in the middle of an area (a panel without data).
fn centred_text<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> Drawn {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FONT, 16).into_font())
        .color(&RGBColor(90, 90, 90))
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
    area.draw_text(text, &style, (w as i32 / 2, h as i32 / 2)).d()
}

/// How a series is marked.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mark {
    Dot,
    Triangle,
    Cross,
}

/// One series of a scatter or line plot.
#[derive(Debug, Clone)]
struct Series {
    name: String,
    colour: RGBColor,
    points: Vec<(f64, f64)>,
    /// Symmetric error bars, one per point (empty: none).
    errors: Vec<f64>,
    mark: Mark,
    /// Join the points with a line (dashed if `dashed`).
    line: bool,
    dashed: bool,
}

impl Series {
    fn dots(name: impl Into<String>, colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            colour,
            points,
            errors: Vec::new(),
            mark: Mark::Dot,
            line: false,
            dashed: false,
        }
    }
}

/// A scatter or line plot, optionally with the diagonal y = x.
#[derive(Debug, Clone)]
struct XyPlot {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    diagonal: bool,
    /// Horizontal reference lines.
    h_lines: Vec<f64>,
    size: (u32, u32),
    /// Integer ticks on x (path lengths).
    integer_x: bool,
    /// Tick labels on y in scientific notation (energies).
    scientific_y: bool,
}

impl XyPlot {
    fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        XyPlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            diagonal: false,
            h_lines: Vec::new(),
            size: (900, 620),
            integer_x: false,
            scientific_y: false,
        }
    }

    fn points(&self) -> usize {
        self.series.iter().map(|s| s.points.len()).sum()
    }
}

impl Plot for XyPlot {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let xs = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = self.series.iter().flat_map(|s| {
            s.points.iter().enumerate().flat_map(move |(k, p)| {
                let e = s.errors.get(k).copied().unwrap_or(0.0);
                [p.1 - e, p.1 + e]
            })
        });
        let (mut xr, mut yr) = (span(xs, 0.06), span(ys.chain(self.h_lines.iter().copied()), 0.08));
        if self.diagonal {
            let both = span([xr.start, xr.end, yr.start, yr.end], 0.0);
            xr = both.clone();
            yr = both;
        }
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, (FONT, 20))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(68)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .d()?;
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(WHITE)
            .bold_line_style(GRID);
        let int_fmt = |v: &f64| format!("{v:.0}");
        let x_fmt = tick_format(&xr);
        let y_fmt = tick_format(&yr);
        let y_sci = |v: &f64| {
            if *v == 0.0 {
                "0".to_string()
            } else {
                format!("{v:.1e}")
            }
        };
        if self.integer_x {
            let ticks = ((xr.end - xr.start).round() as usize + 1).clamp(2, 12);
            mesh.x_labels(ticks).x_label_formatter(&int_fmt);
        } else {
            mesh.x_label_formatter(&x_fmt);
        }
        if self.scientific_y {
            mesh.y_label_formatter(&y_sci);
        } else {
            mesh.y_label_formatter(&y_fmt);
        }
        mesh.draw().d()?;
        if self.diagonal {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(xr.start, xr.start), (xr.end, xr.end)],
                    BLACK.mix(0.6).stroke_width(1),
                )))
                .d()?
                .label("y = x")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.6)));
        }
        for &h in &self.h_lines {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(xr.start, h), (xr.end, h)],
                    BLACK.mix(0.4).stroke_width(1),
                )))
                .d()?;
        }
        for s in &self.series {
            let c = s.colour;
            if s.line && s.points.len() > 1 {
                if s.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(s.points.clone(), 8, 5, c.stroke_width(2)))
                        .d()?;
                } else {
                    chart
                        .draw_series(LineSeries::new(s.points.clone(), c.stroke_width(2)))
                        .d()?;
                }
            }
            for (k, &(x, y)) in s.points.iter().enumerate() {
                if let Some(&e) = s.errors.get(k).filter(|e| **e > 0.0) {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(x, y - e), (x, y + e)],
                            c.stroke_width(1),
                        )))
                        .d()?;
                }
            }
            let anno = match s.mark {
                Mark::Dot => chart.draw_series(
                    s.points
                        .iter()
                        .map(|&p| Circle::new(p, 4, c.mix(0.75).filled()).into_dyn()),
                ),
                Mark::Triangle => chart.draw_series(
                    s.points
                        .iter()
                        .map(|&p| TriangleMarker::new(p, 6, c.mix(0.85).filled()).into_dyn()),
                ),
                Mark::Cross => chart.draw_series(
                    s.points
                        .iter()
                        .map(|&p| Cross::new(p, 5, c.stroke_width(2)).into_dyn()),
                ),
            }
            .d()?;
            if !s.name.is_empty() {
                let mark = s.mark;
                anno.label(s.name.as_str()).legend(move |(x, y)| match mark {
                    Mark::Dot => Circle::new((x + 9, y), 4, c.filled()).into_dyn(),
                    Mark::Triangle => TriangleMarker::new((x + 9, y), 6, c.filled()).into_dyn(),
                    Mark::Cross => Cross::new((x + 9, y), 5, c.stroke_width(2)).into_dyn(),
                });
            }
        }
        if self.diagonal || self.series.iter().any(|s| !s.name.is_empty()) {
            let all: Vec<(f64, f64)> = self
                .series
                .iter()
                .flat_map(|s| s.points.iter().copied())
                .collect();
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font((FONT, 14))
                .position(emptiest_corner(&all, &xr, &yr))
                .draw()
                .d()?;
        }
        if self.points() == 0 {
            centred_text(area, "no data")?;
        }
        Ok(())
    }
}

/// One series of a histogram plot: bar heights over the histogram's bins.
#[derive(Debug, Clone)]
struct Bars {
    name: String,
    colour: RGBColor,
    histogram: Histogram,
    heights: Vec<f64>,
}

/// Overlaid histograms (translucent bars with a step outline) and vertical reference lines.
#[derive(Debug, Clone)]
struct HistPlot {
    title: String,
    x_label: String,
    y_label: String,
    bars: Vec<Bars>,
    /// Vertical lines: position, dashed, colour.
    v_lines: Vec<(f64, bool, RGBColor)>,
    x_range: Option<Range<f64>>,
    size: (u32, u32),
    title_size: u32,
    legend: bool,
    /// Labels at data points (x, y), written from x to the right just above y.
    texts: Vec<(f64, f64, String)>,
}

impl HistPlot {
    fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        HistPlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            bars: Vec::new(),
            v_lines: Vec::new(),
            x_range: None,
            size: (900, 620),
            title_size: 20,
            legend: true,
            texts: Vec::new(),
        }
    }
}

impl Plot for HistPlot {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let xr = self.x_range.clone().unwrap_or_else(|| {
            span(
                self.bars
                    .iter()
                    .flat_map(|b| b.histogram.edges.iter().copied())
                    .chain(self.v_lines.iter().map(|v| v.0)),
                0.02,
            )
        });
        let top = self
            .bars
            .iter()
            .flat_map(|b| b.heights.iter().copied())
            .fold(0.0f64, f64::max);
        let headroom = if self.texts.is_empty() { 1.12 } else { 1.22 };
        let yr = 0.0..if top > 0.0 { top * headroom } else { 1.0 };
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, (FONT, self.title_size))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(62)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .d()?;
        let x_fmt = tick_format(&xr);
        let integer = self
            .bars
            .iter()
            .all(|b| b.heights.iter().all(|h| h.fract() == 0.0));
        let y_fmt = tick_format(&yr);
        let y_int = |v: &f64| format!("{v:.0}");
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(WHITE)
            .bold_line_style(GRID)
            .x_label_formatter(&x_fmt);
        if integer {
            // Count axes: whole numbers only.
            mesh.y_labels((yr.end.floor() as usize + 1).clamp(2, 10))
                .y_label_formatter(&y_int);
        } else {
            mesh.y_label_formatter(&y_fmt);
        }
        mesh.draw().d()?;
        for b in &self.bars {
            let c = b.colour;
            let edges = &b.histogram.edges;
            chart
                .draw_series(
                    b.heights
                        .iter()
                        .enumerate()
                        .filter(|(_, h)| **h > 0.0)
                        .map(|(k, &h)| {
                            Rectangle::new([(edges[k], 0.0), (edges[k + 1], h)], c.mix(0.35).filled())
                        }),
                )
                .d()?;
            // The step outline of each run of non-empty bins (none along empty stretches, where
            // it would hide the other series' outlines on the axis).
            let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
            let mut run: Vec<(f64, f64)> = Vec::new();
            for (k, &h) in b.heights.iter().enumerate() {
                if h > 0.0 {
                    if run.is_empty() {
                        run.push((edges[k], 0.0));
                    }
                    run.push((edges[k], h));
                    run.push((edges[k + 1], h));
                } else if !run.is_empty() {
                    run.push((edges[k], 0.0));
                    runs.push(std::mem::take(&mut run));
                }
            }
            if let (false, Some(&last)) = (run.is_empty(), edges.last()) {
                run.push((last, 0.0));
                runs.push(run);
            }
            let anno = chart
                .draw_series(runs.into_iter().map(|r| PathElement::new(r, c.stroke_width(2))))
                .d()?;
            if self.legend && !b.name.is_empty() {
                anno.label(b.name.as_str())
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.mix(0.5).filled()));
            }
        }
        for &(x, dashed, c) in &self.v_lines {
            if dashed {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(x, yr.start), (x, yr.end)],
                        7,
                        5,
                        c.stroke_width(2),
                    ))
                    .d()?;
            } else {
                chart
                    .draw_series(LineSeries::new(
                        vec![(x, yr.start), (x, yr.end)],
                        c.stroke_width(2),
                    ))
                    .d()?;
            }
        }
        let text_style = TextStyle::from((FONT, 13).into_font())
            .color(&RGBColor(60, 60, 60))
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Bottom,
            ));
        for (x, y, text) in &self.texts {
            chart
                .draw_series(std::iter::once(Text::new(
                    text.clone(),
                    (*x, *y + 0.02 * (yr.end - yr.start)),
                    text_style.clone(),
                )))
                .d()?;
        }
        if self.legend && self.bars.iter().any(|b| !b.name.is_empty()) {
            let text_width = 0.3 * (xr.end - xr.start);
            let tops: Vec<(f64, f64)> = self
                .bars
                .iter()
                .flat_map(|b| {
                    b.histogram
                        .centres()
                        .into_iter()
                        .zip(b.heights.iter().copied())
                        .flat_map(|(x, h)| [(x, h), (x, 0.5 * h), (x, 0.0)])
                        .collect::<Vec<_>>()
                })
                .chain(
                    self.texts
                        .iter()
                        .flat_map(|(x, y, _)| [(*x, *y), (x + 0.5 * text_width, *y), (x + text_width, *y)]),
                )
                .collect();
            let corner = match emptiest_corner(&tops, &xr, &yr) {
                SeriesLabelPosition::UpperRight | SeriesLabelPosition::LowerRight => {
                    SeriesLabelPosition::UpperRight
                }
                _ => SeriesLabelPosition::UpperLeft,
            };
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font((FONT, 14))
                .position(corner)
                .draw()
                .d()?;
        }
        if self.bars.iter().all(|b| b.histogram.total() == 0) {
            centred_text(area, "no data")?;
        }
        Ok(())
    }
}

/// Two plots side by side.
struct SideBySide<A, B>(A, B, (u32, u32));

impl<A: Plot, B: Plot> Plot for SideBySide<A, B> {
    fn size(&self) -> (u32, u32) {
        self.2
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let (w, _) = area.dim_in_pixel();
        let (l, r) = area.split_horizontally(w / 2);
        self.0.draw(&l)?;
        self.1.draw(&r)
    }
}

/// Panels in a grid under a common title.
struct Grid<P> {
    title: String,
    panels: Vec<P>,
    cols: usize,
    size: (u32, u32),
}

impl<P: Plot> Plot for Grid<P> {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let area = area.titled(&self.title, (FONT, 22)).d()?;
        if self.panels.is_empty() {
            return centred_text(&area, "no data");
        }
        let cols = self.cols.max(1);
        let rows = self.panels.len().div_ceil(cols);
        let cells = area.split_evenly((rows, cols));
        for (p, cell) in self.panels.iter().zip(&cells) {
            p.draw(cell)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The network (Fig 4 and 8).

struct NetworkNode {
    id: i64,
    pos: (f64, f64),
    log10_energy: Option<f64>,
    label: String,
    explored: bool,
}

struct NetworkPlot {
    title: String,
    nodes: Vec<NetworkNode>,
    /// Polylines of the edges (bowed when several join one pair, loops for self-loops).
    edges: Vec<Vec<(f64, f64)>>,
    scale: ColourScale,
    start: Option<i64>,
    rings: i64,
}

impl NetworkPlot {
    /// Build the picture of `net` restricted to the minima `keep` accepts.
    fn of(net: &Network, title: &str, keep: impl Fn(i64) -> bool) -> NetworkPlot {
        let minima: Vec<_> = net.minima.iter().filter(|m| keep(m.id)).collect();
        let ring: Vec<RingNode> = minima
            .iter()
            .map(|m| RingNode {
                id: m.id,
                depth: m.depth,
                parent: m.parent,
            })
            .collect();
        let pos = layout::ring_layout(&ring);
        let nodes: Vec<NetworkNode> = minima
            .iter()
            .map(|m| NetworkNode {
                id: m.id,
                pos: pos[&m.id],
                log10_energy: stats::log10_positive(m.energy),
                label: m.label.clone(),
                explored: net.is_explored(m.id),
            })
            .collect();
        // The colour scale spans the jammed minima: a floppy minimum's energy is numerically zero,
        // an unstable one's often too, and either would stretch the scale over tens of decades.
        let scale = ColourScale::spanning(
            nodes
                .iter()
                .filter(|n| n.label == "jammed")
                .filter_map(|n| n.log10_energy),
        );
        let mut groups: BTreeMap<(i64, i64), Vec<(i64, i64)>> = BTreeMap::new();
        for e in &net.edges {
            if keep(e.from_minimum) && keep(e.to_minimum) {
                let key = (e.from_minimum.min(e.to_minimum), e.from_minimum.max(e.to_minimum));
                groups
                    .entry(key)
                    .or_default()
                    .push((e.from_minimum, e.to_minimum));
            }
        }
        let mut edges = Vec::new();
        for ((a, b), list) in groups {
            let (pa, pb) = (pos[&a], pos[&b]);
            let m = list.len();
            for k in 0..m {
                if a == b {
                    edges.push(layout::self_loop(pa, 0.12 + 0.05 * k as f64, 24));
                } else {
                    let bow = if m == 1 {
                        0.0
                    } else {
                        0.12 * (k as f64 - 0.5 * (m - 1) as f64)
                    };
                    edges.push(layout::bowed_edge(pa, pb, bow, 16));
                }
            }
        }
        NetworkPlot {
            title: title.into(),
            rings: minima.iter().map(|m| m.depth).max().unwrap_or(0),
            start: minima.iter().find(|m| m.source == "start").map(|m| m.id),
            nodes,
            edges,
            scale,
        }
    }
}

impl Plot for NetworkPlot {
    fn size(&self) -> (u32, u32) {
        (960, 820)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let area = area.titled(&self.title, (FONT, 20)).d()?;
        let (w, h) = area.dim_in_pixel();
        let side = h.min(w.saturating_sub(150));
        let (net_area, bar_area) = area.split_horizontally(side);
        let r = self.rings.max(1) as f64 + 0.45;
        let mut chart = ChartBuilder::on(&net_area)
            .margin(10)
            .build_cartesian_2d(-r..r, -r..r)
            .d()?;
        // Faint rings at each depth.
        for d in 1..=self.rings {
            let ring: Vec<(f64, f64)> = (0..=96)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / 96.0;
                    (d as f64 * t.cos(), d as f64 * t.sin())
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(ring, RGBColor(225, 225, 225))))
                .d()?;
        }
        chart
            .draw_series(
                self.edges.iter().map(|pts| {
                    PathElement::new(pts.clone(), RGBColor(110, 110, 110).mix(0.55).stroke_width(1))
                }),
            )
            .d()?;
        let radius = (260.0 / (self.nodes.len().max(1) as f64).sqrt()).clamp(3.5, 10.0) as i32;
        for n in &self.nodes {
            let fill = match n.log10_energy {
                Some(v) => rgb(self.scale.colour(v)),
                None => rgb(layout::viridis(0.0)),
            };
            let edge = if n.explored {
                BLACK
            } else {
                RGBColor(150, 150, 150)
            };
            if n.label == "floppy" {
                // Markers are filled whatever the style: an outline is a larger marker beneath.
                chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        n.pos,
                        radius + 5,
                        edge.filled(),
                    )))
                    .d()?;
                chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        n.pos,
                        radius + 3,
                        fill.filled(),
                    )))
                    .d()?;
            } else if n.label == "unstable" {
                let square = |style: ShapeStyle| {
                    EmptyElement::at(n.pos) + Rectangle::new([(-radius, -radius), (radius, radius)], style)
                };
                chart.draw_series(std::iter::once(square(fill.filled()))).d()?;
                chart
                    .draw_series(std::iter::once(square(edge.stroke_width(1))))
                    .d()?;
            } else {
                chart
                    .draw_series(std::iter::once(Circle::new(n.pos, radius, fill.filled())))
                    .d()?;
                chart
                    .draw_series(std::iter::once(Circle::new(n.pos, radius, edge.stroke_width(1))))
                    .d()?;
            }
            if Some(n.id) == self.start {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        n.pos,
                        radius + 4,
                        RED.stroke_width(2),
                    )))
                    .d()?;
            }
        }
        // The colour bar.
        let (lo, hi) = (self.scale.lo, self.scale.hi);
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) };
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(60)
            .margin_bottom(60)
            .margin_left(20)
            .margin_right(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .d()?;
        bar.configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .disable_x_axis()
            .y_desc("log10 E")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .d()?;
        let steps = 64;
        bar.draw_series((0..steps).map(|k| {
            let a = lo + (hi - lo) * k as f64 / steps as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                rgb(layout::viridis(k as f64 / (steps - 1) as f64)).filled(),
            )
        }))
        .d()?;
        if self.nodes.is_empty() {
            centred_text(&net_area, "no minima")?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Configurations (disks in the box) and transitions (Fig 3).

/// Points of a circle in data coordinates.
fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / 72.0;
            (c.0 + r * t.cos(), c.1 + r * t.sin())
        })
        .collect()
}

/// The outline styles of Fig 3: solid (the minimum), dashed (the saddle), dotted (the far
/// minimum).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outline {
    Solid,
    Dashed,
    Dotted,
}

/// One state drawn as outlines.
struct Overlay {
    coords: Vec<f64>,
    colour: RGBColor,
    outline: Outline,
}

/// A configuration in the box: filled disks, contacts, rattlers; or several states as outlines.
struct BoxPlot {
    title: String,
    radii: Vec<f64>,
    box_size: (f64, f64),
    /// A configuration drawn filled, with its contacts and rattlers.
    filled: Option<FilledState>,
    overlays: Vec<Overlay>,
}

struct FilledState {
    coords: Vec<f64>,
    rattlers: BTreeSet<usize>,
    pairs: Vec<(usize, usize)>,
    walls: Vec<(usize, crate::model::Wall)>,
}

impl BoxPlot {
    fn draw_on<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let (lx, ly) = self.box_size;
        let area = area.titled(&self.title, (FONT, 16)).d()?;
        let (w, h) = area.dim_in_pixel();
        // Keep the box square in pixels: centre a square sub-area.
        let side = w.min(h);
        let (x0, y0) = ((w - side) / 2, (h - side) / 2);
        let sub = area.margin(y0, y0, x0, x0);
        let pad = 0.02 * lx.max(ly);
        let mut chart = ChartBuilder::on(&sub)
            .margin(6)
            .build_cartesian_2d(-pad..lx + pad, -pad..ly + pad)
            .d()?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (lx, 0.0), (lx, ly), (0.0, ly), (0.0, 0.0)],
                BLACK.stroke_width(2),
            )))
            .d()?;
        let large = self.radii.iter().copied().fold(0.0f64, f64::max);
        if let Some(f) = &self.filled {
            for (i, &r) in self.radii.iter().enumerate() {
                let c = (f.coords[2 * i], f.coords[2 * i + 1]);
                let pts = circle(c, r);
                if f.rattlers.contains(&i) {
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            pts.clone(),
                            RGBColor(235, 235, 235).filled(),
                        )))
                        .d()?;
                    chart
                        .draw_series(std::iter::once(DashedPathElement::new(
                            pts,
                            5,
                            4,
                            RGBColor(120, 120, 120).stroke_width(1),
                        )))
                        .d()?;
                } else {
                    let fill = if r >= large - 1e-12 {
                        RGBColor(158, 202, 225)
                    } else {
                        RGBColor(253, 208, 162)
                    };
                    chart
                        .draw_series(std::iter::once(Polygon::new(pts.clone(), fill.filled())))
                        .d()?;
                    chart
                        .draw_series(std::iter::once(PathElement::new(pts, BLACK.stroke_width(1))))
                        .d()?;
                }
            }
            let contact = RGBColor(200, 30, 30).stroke_width(2);
            for &(i, j) in &f.pairs {
                let a = (f.coords[2 * i], f.coords[2 * i + 1]);
                let b = (f.coords[2 * j], f.coords[2 * j + 1]);
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![a, b], contact)))
                    .d()?;
            }
            for &(i, wall) in &f.walls {
                use crate::model::Wall;
                let (x, y) = (f.coords[2 * i], f.coords[2 * i + 1]);
                let to = match wall {
                    Wall::Left => (0.0, y),
                    Wall::Right => (lx, y),
                    Wall::Bottom => (x, 0.0),
                    Wall::Top => (x, ly),
                };
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(x, y), to], contact)))
                    .d()?;
            }
            for (i, _) in self.radii.iter().enumerate() {
                let c = (f.coords[2 * i], f.coords[2 * i + 1]);
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{i}"),
                        c,
                        (FONT, 11).into_font().color(&RGBColor(60, 60, 60)).pos(
                            plotters::style::text_anchor::Pos::new(
                                plotters::style::text_anchor::HPos::Center,
                                plotters::style::text_anchor::VPos::Center,
                            ),
                        ),
                    )))
                    .d()?;
            }
        }
        for o in &self.overlays {
            let c = o.colour;
            for (i, &r) in self.radii.iter().enumerate() {
                let pts = circle((o.coords[2 * i], o.coords[2 * i + 1]), r);
                let dyn_el = match o.outline {
                    Outline::Solid => PathElement::new(pts, c.stroke_width(2)).into_dyn(),
                    Outline::Dashed => DashedPathElement::new(pts, 6, 4, c.stroke_width(2)).into_dyn(),
                    Outline::Dotted => {
                        DottedPathElement::new(pts, 0, 6, move |p| Circle::new(p, 1, c.filled())).into_dyn()
                    }
                };
                chart.draw_series(std::iter::once(dyn_el)).d()?;
            }
        }
        Ok(())
    }
}

impl Plot for BoxPlot {
    fn size(&self) -> (u32, u32) {
        (620, 640)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        self.draw_on(area)
    }
}

/// Configurations side by side, with a legend line at the bottom.
struct BoxRow {
    title: String,
    panels: Vec<BoxPlot>,
    footer: String,
    size: (u32, u32),
}

impl Plot for BoxRow {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let area = area.titled(&self.title, (FONT, 20)).d()?;
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h.saturating_sub(30));
        let cells = top.split_evenly((1, self.panels.len().max(1)));
        for (p, cell) in self.panels.iter().zip(&cells) {
            p.draw_on(cell)?;
        }
        let (w, _) = bottom.dim_in_pixel();
        let style = TextStyle::from((FONT, 14).into_font()).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
        bottom.draw_text(&self.footer, &style, (w as i32 / 2, 14)).d()
    }
}

/// Fig 3: for each transition, the minimum, saddle and far minimum overlaid, and the energy
/// along the path underneath.
struct TransitionPlot {
    title: String,
    columns: Vec<(BoxPlot, XyPlot)>,
    footer: String,
}

impl Plot for TransitionPlot {
    fn size(&self) -> (u32, u32) {
        (520 * self.columns.len().max(1) as u32, 930)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        let area = area.titled(&self.title, (FONT, 20)).d()?;
        let (w, h) = area.dim_in_pixel();
        let (area, bottom) = area.split_vertically(h.saturating_sub(28));
        let style = TextStyle::from((FONT, 15).into_font()).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
        bottom.draw_text(&self.footer, &style, (w as i32 / 2, 12)).d()?;
        let cells = area.split_evenly((1, self.columns.len().max(1)));
        for ((config, energy), cell) in self.columns.iter().zip(&cells) {
            let (_, h) = cell.dim_in_pixel();
            let (top, bottom) = cell.split_vertically(h * 58 / 100);
            config.draw_on(&top)?;
            energy.draw(&bottom)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Building every figure.

/// Collects the figures drawn and missing.
struct Out<'a> {
    dir: &'a Path,
    figures: Vec<FigureEntry>,
    missing: Vec<MissingFigure>,
}

struct Meta<'s> {
    id: String,
    paper: &'s str,
    title: String,
    caption: String,
    points: usize,
    store: Option<usize>,
    note: Option<String>,
}

impl Out<'_> {
    fn add(&mut self, plot: &impl Plot, m: Meta<'_>) -> Result<()> {
        let (svg, png) = render(plot, self.dir, &m.id)?;
        self.figures.push(FigureEntry {
            id: m.id,
            paper: m.paper.into(),
            title: m.title,
            caption: m.caption,
            points: m.points,
            store: m.store,
            note: m.note,
            svg,
            png,
        });
        Ok(())
    }

    fn lack(
        &mut self,
        id: String,
        paper: &str,
        title: &str,
        reason: String,
        produce: String,
        store: Option<usize>,
    ) {
        self.missing.push(MissingFigure {
            id,
            paper: paper.into(),
            title: title.into(),
            reason,
            produce,
            store,
        });
    }
}

/// Why a figure of random minima is missing when no random store is given.
fn random_missing(figure: &str) -> String {
    format!(
        "no random store is given: {figure} needs minima drawn from uniformly random starts, each explored \
         independently (model.md section 6, \"sampling\": \"random\"); the store(s) given used hydra sampling, \
         whose minima are all reached from one start"
    )
}

/// How to produce the random store, and report it with the stores given.
fn random_produce(nets: &[Network]) -> String {
    let dbs: Vec<String> = nets
        .iter()
        .map(|n| format!("--db {}", n.path.display()))
        .collect();
    format!(
        "run the paper's random baseline, jobs/random.json (400 minima from random starts, the first 25 jammed \
         ones explored independently with 128 strings each): hydra-batch init --job jobs/random.json --db random.db \
         && hydra-batch run --db random.db; then report it together with the hydra store(s): hydra-batch report {} \
         --db random.db --out DIR",
        dbs.join(" ")
    )
}

/// The random stores among `nets`, with their 1-based indices.
fn random_stores(nets: &[Network]) -> Vec<(usize, &Network)> {
    nets.iter()
        .enumerate()
        .filter(|(_, n)| n.is_random())
        .map(|(k, n)| (k + 1, n))
        .collect()
}

/// "store 1", "stores 1 and 3", "stores 1, 2 and 4".
fn store_list(indices: &[usize]) -> String {
    let names: Vec<String> = indices.iter().map(|k| k.to_string()).collect();
    match names.len() {
        0 => "no store".into(),
        1 => format!("store {}", names[0]),
        n => format!("stores {} and {}", names[..n - 1].join(", "), names[n - 1]),
    }
}

/// Draw every figure the stores have data for into `dir`; list the others.
pub fn render_all(nets: &[Network], dir: &Path) -> Result<(Vec<FigureEntry>, Vec<MissingFigure>)> {
    register_font()?;
    let mut out = Out {
        dir,
        figures: Vec::new(),
        missing: Vec::new(),
    };
    random_energies(&mut out, nets)?;
    energy_histogram(&mut out, nets)?;
    refound_energies(&mut out, nets)?;
    saddles_per_minimum(&mut out, nets)?;
    random_barrier_symmetry(&mut out, nets)?;
    hop_correlation(&mut out, nets)?;
    for (k, net) in nets.iter().enumerate() {
        let s = k + 1;
        if net.is_random() {
            // Independent minima at depth 0: no network grown from one start to draw in rings,
            // and every edge is one of Fig 7a-b.
            random_network_note(&mut out, nets, net, s);
        } else {
            network(&mut out, net, s)?;
        }
        configurations(&mut out, net, s)?;
        transitions(&mut out, net, s)?;
        if !net.is_random() {
            barrier_symmetry(&mut out, net, s, false)?;
            barrier_symmetry(&mut out, net, s, true)?;
        }
        barriers_by_energy(&mut out, net, s)?;
    }
    out.figures.sort_by_key(|f| order_key(&f.id));
    out.missing.sort_by_key(|f| order_key(&f.id));
    Ok((out.figures, out.missing))
}

/// Sort key of a figure id in the paper's order: `config-s2` < `fig02` < `fig03-s1` < ... (per
/// store figures of one kind by store index).
pub fn order_key(id: &str) -> String {
    let (kind, store) = match id.rsplit_once("-s") {
        Some((k, n)) if n.chars().all(|c| c.is_ascii_digit()) => (k, n),
        _ => (id, ""),
    };
    let kind = if kind == "config" { "fig01" } else { kind };
    format!("{kind:<8}{store:>6}")
}

fn store_tag(nets: &[Network], s: usize) -> String {
    if nets.len() > 1 {
        format!(" [store {s}]")
    } else {
        String::new()
    }
}

/// Width in log10 E of the bins of Fig 2 and 5a.
const ENERGY_BIN: f64 = 0.25;

/// `1e-20` as the captions write it.
fn floor_text() -> String {
    format!("{:.0e}", stats::NUMERICAL_ZERO)
}

/// The label over the floor bin of a log10 E histogram, at the height of its tallest bar.
fn floor_label(plot: &mut HistPlot, floor: (f64, f64), what: String) {
    let k = plot
        .bars
        .first()
        .map(|b| b.histogram.edges.partition_point(|&e| e < floor.0))
        .unwrap_or(0);
    let height = plot
        .bars
        .iter()
        .filter_map(|b| b.heights.get(k).copied())
        .fold(0.0f64, f64::max);
    plot.texts.push((floor.0, height, what));
}

/// How a store's energies below the floor are described in a caption.
fn below_floor_text(l: &stats::LogEnergies) -> String {
    if l.below_floor == 0 {
        String::new()
    } else if l.zero > 0 {
        format!(
            " ({} below {}, {} of them with E = 0)",
            l.below_floor,
            floor_text(),
            l.zero
        )
    } else {
        format!(" ({} below {})", l.below_floor, floor_text())
    }
}

/// The energies a log10 E histogram shows for a store: the random draws of a random store
/// (minima its descents reached are not a random sample), every minimum of a hydra store.
fn sampled_energies(net: &Network) -> Vec<f64> {
    if net.is_random() {
        net.draws().map(|m| m.energy).collect()
    } else {
        net.minima.iter().map(|m| m.energy).collect()
    }
}

/// Fig 2: histograms of log10 E of the random draws, jammed vs floppy (and unstable), one
/// panel per random store.
fn random_energies(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let randoms = random_stores(nets);
    if randoms.is_empty() {
        out.lack(
            "fig02".into(),
            "Fig 2",
            "log10 E of random minima, jammed vs floppy",
            random_missing("Fig 2"),
            random_produce(nets),
            None,
        );
        return Ok(());
    }
    let labels: [(&str, RGBColor); 3] = [
        ("jammed", palette(0)),
        ("floppy", palette(1)),
        ("unstable", palette(3)),
    ];
    // Per store, per label: the log10 energies with the floor bin.
    let split: Vec<Vec<stats::LogEnergies>> = randoms
        .iter()
        .map(|(_, net)| {
            labels
                .iter()
                .map(|(label, _)| {
                    let e: Vec<f64> = net
                        .draws()
                        .filter(|m| m.label == *label)
                        .map(|m| m.energy)
                        .collect();
                    stats::log_energies_with_floor(&e, stats::NUMERICAL_ZERO, ENERGY_BIN)
                })
                .collect()
        })
        .collect();
    let all: Vec<f64> = split
        .iter()
        .flatten()
        .flat_map(|l| l.values.iter().copied())
        .collect();
    let points = all.len();
    if points == 0 {
        out.lack(
            "fig02".into(),
            "Fig 2",
            "log10 E of random minima, jammed vs floppy",
            format!(
                "the random {} hold no minimum drawn from a random start",
                store_list(&randoms.iter().map(|r| r.0).collect::<Vec<_>>())
            ),
            "hydra-batch init --job jobs/random.json --db random.db".into(),
            None,
        );
        return Ok(());
    }
    let edges = stats::aligned_edges(&all, ENERGY_BIN);
    let x_range = span(edges.iter().copied(), 0.02);
    let floor = split[0][0].floor_bin();
    let mut panels = Vec::new();
    let mut parts = Vec::new();
    let mut floor_parts = Vec::new();
    for ((s, net), per_label) in randoms.iter().zip(&split) {
        let drawn: usize = per_label.iter().map(|l| l.values.len() + l.non_finite).sum();
        let starts = net
            .job
            .random_minima
            .map_or(String::new(), |n| format!(" from {n} random starts"));
        let title = if randoms.len() == 1 {
            format!("Fig 2: log10 E of {drawn} random minima ({})", net.job.name)
        } else {
            format!("store {s}: {}: {drawn} minima{starts}", net.label())
        };
        let mut plot = HistPlot::new(&title, "log10 E", "minima");
        let mut counts = Vec::new();
        let mut below = Vec::new();
        for ((label, colour), l) in labels.iter().zip(per_label) {
            if *label == "unstable" && l.values.is_empty() {
                continue;
            }
            let h = stats::histogram(&l.values, &edges);
            counts.push(format!("{} {label}{}", l.values.len(), below_floor_text(l)));
            if l.below_floor > 0 {
                below.push(format!("{} {label}", l.below_floor));
            }
            plot.bars.push(Bars {
                name: format!("{label} ({})", l.values.len()),
                colour: *colour,
                heights: h.counts.iter().map(|&c| c as f64).collect(),
                histogram: h,
            });
        }
        let below_total: usize = per_label.iter().map(|l| l.below_floor).sum();
        if below_total > 0 {
            floor_label(&mut plot, floor, format!("E < {}: {below_total}", floor_text()));
            floor_parts.push(format!("{}: {}", net.job.name, below.join(", ")));
        }
        plot.x_range = Some(x_range.clone());
        if randoms.len() > 1 {
            plot.title_size = 16;
        }
        let descents = net.minima.len() - drawn;
        parts.push(format!(
            "{} ({} strings, nu {}): {drawn} distinct minima{starts} (a start reaching a minimum already drawn adds none): {}; \
             the {descents} minima the descents of its explored minima reached are not random draws and are left out",
            net.job.name,
            net.job.strings_per_minimum,
            net.nu(),
            counts.join(", ")
        ));
        panels.push(plot);
    }
    let floor_note = if floor_parts.is_empty() {
        String::new()
    } else {
        format!(
            " Energies below {f} are numerically zero (round-off of a floppy state, or exactly 0 when no disk \
             touches another or a wall); they are counted in the one bin [{a}, {b}) at the left end of the axis, \
             labelled \"E < {f}\": {}.",
            floor_parts.join("; "),
            f = floor_text(),
            a = floor.0,
            b = floor.1
        )
    };
    let caption = format!(
        "Histogram (bins of {ENERGY_BIN} in log10 E, counts) of the energies of the minima drawn from uniformly \
         random starts (minima.sample set), by label: jammed, floppy (no disk left after removing rattlers) and \
         unstable if any. {}.{floor_note}",
        parts.join("; ")
    );
    let meta = Meta {
        id: "fig02".into(),
        paper: "Fig 2",
        title: "log10 E of random minima, jammed vs floppy".into(),
        caption,
        points,
        store: None,
        note: None,
    };
    if panels.len() == 1 {
        let plot = panels.pop().expect("one panel");
        out.add(&plot, meta)
    } else {
        let rows = panels.len() as u32;
        let grid = Grid {
            title: "Fig 2: log10 E of random minima, jammed vs floppy".into(),
            cols: 1,
            size: (900, 60 + 400 * rows),
            panels,
        };
        out.add(&grid, meta)
    }
}

/// Fig 5a: histograms of log10 E, one per store: the random draws of a random store, every
/// minimum of a hydra store.
fn energy_histogram(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let per: Vec<stats::LogEnergies> = nets
        .iter()
        .map(|n| stats::log_energies_with_floor(&sampled_energies(n), stats::NUMERICAL_ZERO, ENERGY_BIN))
        .collect();
    let all: Vec<f64> = per.iter().flat_map(|l| l.values.iter().copied()).collect();
    let edges = stats::aligned_edges(&all, ENERGY_BIN);
    let (random, hydra) = (
        nets.iter().filter(|n| n.is_random()).count(),
        nets.iter().filter(|n| !n.is_random()).count(),
    );
    let kinds = match (random > 0, hydra > 0) {
        (true, true) => "random vs hydra",
        (true, false) => "random",
        _ => "hydra",
    };
    let mut plot = HistPlot::new(
        &format!("Fig 5a: log10 E of the minima found ({kinds})"),
        "log10 E",
        "fraction of minima",
    );
    let mut parts = Vec::new();
    for (k, (net, l)) in nets.iter().zip(&per).enumerate() {
        let h = stats::histogram(&l.values, &edges);
        let what = if net.is_random() {
            "minima drawn from random starts"
        } else {
            "minima"
        };
        parts.push(format!(
            "{} [store {}]: {} {what}{}{}",
            net.kind_label(),
            k + 1,
            l.values.len(),
            below_floor_text(l),
            if l.non_finite > 0 {
                format!(", {} with a non-finite energy not shown", l.non_finite)
            } else {
                String::new()
            }
        ));
        plot.bars.push(Bars {
            name: format!("{}{}", net.kind_label(), store_tag(nets, k + 1)),
            colour: palette(k),
            heights: h.frequencies(),
            histogram: h,
        });
    }
    let below: usize = per.iter().map(|l| l.below_floor).sum();
    let floor = per[0].floor_bin();
    if below > 0 {
        floor_label(&mut plot, floor, format!("E < {}", floor_text()));
    }
    let points = per.iter().map(|l| l.values.len()).sum();
    let note = if random == 0 {
        Some(format!(
            "The paper overlays the minima of random sampling (minima from uniformly random starts); no random \
             store is given. To produce one: {}.",
            random_produce(nets)
        ))
    } else if hydra == 0 {
        Some(
            "The paper overlays the minima of a hydra run (one start, breadth first); report a hydra store, e.g. \
             of jobs/paper.json, together with the random store(s)."
                .to_string(),
        )
    } else {
        None
    };
    out.add(
        &plot,
        Meta {
            id: "fig05a".into(),
            paper: "Fig 5a",
            title: format!("Energies of the minima ({kinds})"),
            caption: format!(
                "Histogram of log10 E (bins of {ENERGY_BIN}) as a fraction of each store's minima, the legend naming \
                 each store's sampling: for a hydra store every minimum it found, for a random store the minima \
                 drawn from random starts (not those the descents of its explored minima reached). {}{}.",
                if below > 0 {
                    format!(
                        "Energies below {f} (numerically zero) are counted in the bin [{}, {}) labelled \"E < {f}\". ",
                        floor.0,
                        floor.1,
                        f = floor_text()
                    )
                } else {
                    String::new()
                },
                parts.join("; ")
            ),
            points,
            store: None,
            note,
        },
    )
}

/// Fig 5b: the energy of a minimum as stored against its energy when found again at the end of
/// another string's descent.
fn refound_energies(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let mut plot = XyPlot::new(
        "Fig 5b: one minimum, stored vs found again",
        "log10 E stored (start of its strings, or first found)",
        "log10 E at the end of a later descent",
    );
    plot.diagonal = true;
    let mut parts = Vec::new();
    let mut points = 0;
    for (k, net) in nets.iter().enumerate() {
        let seeded: BTreeSet<i64> = net
            .minima
            .iter()
            .filter(|m| m.source == "start")
            .map(|m| m.id)
            .collect();
        let ends: Vec<(i64, i64)> = net.edges.iter().map(|e| (e.id, e.to_minimum)).collect();
        let again: BTreeSet<i64> = stats::rediscoveries(&ends, &seeded).into_iter().collect();
        let (mut explored, mut other, mut dropped) = (Vec::new(), Vec::new(), 0);
        for e in net.edges.iter().filter(|e| again.contains(&e.id)) {
            let far = e.path_energies.last().copied().and_then(stats::log10_positive);
            match (net.log10_energy(e.to_minimum), far) {
                (Some(x), Some(y)) if net.is_explored(e.to_minimum) => explored.push((x, y)),
                (Some(x), Some(y)) => other.push((x, y)),
                _ => dropped += 1,
            }
        }
        let worst = explored
            .iter()
            .chain(&other)
            .map(|(x, y)| (y - x).abs())
            .fold(0.0f64, f64::max);
        parts.push(format!(
            "{}: {} re-found (edges into a known minimum), {} into explored minima, largest |y - x| {:.2e}{}",
            net.label(),
            explored.len() + other.len(),
            explored.len(),
            worst,
            if dropped > 0 {
                format!(", {dropped} with E = 0 not shown")
            } else {
                String::new()
            }
        ));
        points += explored.len() + other.len();
        let tag = store_tag(nets, k + 1);
        let mut a = Series::dots(format!("explored minimum{tag}"), palette(2 * k), explored);
        a.mark = Mark::Dot;
        let mut b = Series::dots(format!("found, not explored{tag}"), palette(2 * k + 1), other);
        b.mark = Mark::Triangle;
        plot.series.push(a);
        plot.series.push(b);
    }
    if points == 0 {
        out.lack(
            "fig05b".into(),
            "Fig 5b",
            "Energy of one minimum at the start of a string vs found at the end of another",
            "no edge of the stores reached a minimum that was already known".into(),
            "a longer run, e.g. jobs/demo.json (12 minima x 64 strings) or jobs/paper.json".into(),
            None,
        );
        return Ok(());
    }
    out.add(
        &plot,
        Meta {
            id: "fig05b".into(),
            paper: "Fig 5b",
            title: "One minimum, stored vs found again".into(),
            caption: format!(
                "For every edge whose descent ended at a minimum already in the store (not the edge that \
                 discovered it): x is the energy the store keeps for that minimum (the energy its own strings \
                 start from when it is explored, else the energy at its first discovery), y is the energy of \
                 the far end of this descent (the last of the edge's path_energies), before the identity rule \
                 merged it. The store keeps one energy per minimum, so this is the paper's comparison: {}.",
                parts.join("; ")
            ),
            points,
            store: None,
            note: None,
        },
    )
}

/// Fig 6a and 6b: unique saddles per explored minimum, and the mean barrier, against its energy.
fn saddles_per_minimum(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let mut a = XyPlot::new(
        "Fig 6a: unique saddles per explored minimum",
        "log10 E of the minimum",
        "unique saddles found by its strings",
    );
    let mut b = XyPlot::new(
        "Fig 6b: mean barrier per explored minimum",
        "log10 E of the minimum",
        "mean log10 barrier (+- std/sqrt n)",
    );
    let (mut parts_a, mut parts_b) = (Vec::new(), Vec::new());
    let marks = [Mark::Dot, Mark::Triangle, Mark::Cross];
    for (k, net) in nets.iter().enumerate() {
        let unique = stats::unique_saddles_per_minimum(&net.string_saddles);
        let explored = net.explored();
        let mut pts = Vec::new();
        for &m in &explored {
            if let Some(x) = net.log10_energy(m) {
                pts.push((x, unique.get(&m).copied().unwrap_or(0) as f64));
            }
        }
        parts_a.push(format!("{}: {} minima", net.kind_label(), pts.len()));
        let mut sa = Series::dots(net.kind_label(), palette(k), pts);
        sa.mark = marks[k % marks.len()];
        a.series.push(sa);
        let samples: Vec<(i64, f64)> = net
            .string_saddles
            .iter()
            .filter_map(|&(m, s)| {
                let e = net.minimum(m)?.energy;
                let b = stats::log10_positive(net.saddle(s)?.energy - e)?;
                Some((m, b))
            })
            .collect();
        let means = stats::group_means(&samples);
        let (mut pts, mut errs) = (Vec::new(), Vec::new());
        for (m, me) in &means {
            if let Some(x) = net.log10_energy(*m) {
                pts.push((x, me.mean));
                errs.push(me.sem);
            }
        }
        parts_b.push(format!(
            "{}: {} minima, {} (minimum, saddle) barriers",
            net.kind_label(),
            pts.len(),
            samples.len()
        ));
        let mut sb = Series::dots(net.kind_label(), palette(k), pts);
        sb.errors = errs;
        sb.mark = marks[k % marks.len()];
        b.series.push(sb);
    }
    let configs: BTreeSet<(u64, u64)> = nets
        .iter()
        .map(|n| (n.job.strings_per_minimum, n.nu().to_bits()))
        .collect();
    let note = (configs.len() < 2).then(|| {
        "The paper compares, for the same 25 independent minima, 128 vs 256 strings and nu 2.0 vs 1.5; the \
         stores given have one configuration. To produce the comparison, run jobs/random.json and two copies of \
         it, one with \"strings_per_minimum\": 256 and one with \"params\": {\"climb\": {\"nu\": 1.5}} (the same \
         seeds draw the same minima), and report them together: hydra-batch report --db random.db --db \
         random-256.db --db random-nu15.db --out DIR (series are per store: each covers its own explored \
         minima; Fig 7a-b overlays the three the same way)."
            .to_string()
    });
    let pa = a.points();
    if pa == 0 {
        for (id, paper, title) in [
            ("fig06a", "Fig 6a", "Unique saddles per minimum"),
            ("fig06b", "Fig 6b", "Mean barrier per minimum"),
        ] {
            out.lack(
                id.into(),
                paper,
                title,
                "no store has an explored minimum with E > 0".into(),
                "hydra-batch run on the store(s)".into(),
                None,
            );
        }
        return Ok(());
    }
    out.add(
        &a,
        Meta {
            id: "fig06a".into(),
            paper: "Fig 6a",
            title: "Unique saddles per minimum".into(),
            caption: format!(
                "For each explored minimum, the number of distinct verified saddles its strings reached (new \
                 or already known), against log10 of its energy: {}.",
                parts_a.join("; ")
            ),
            points: pa,
            store: None,
            note: note.clone(),
        },
    )?;
    let pb = b.points();
    out.add(
        &b,
        Meta {
            id: "fig06b".into(),
            paper: "Fig 6b",
            title: "Mean barrier per minimum".into(),
            caption: format!(
                "For each explored minimum, the mean of log10(E(saddle) - E(minimum)) over the distinct saddles \
                 its strings reached, with error bars std/sqrt(n) (sample std; none for n = 1). Barriers span \
                 decades, so the mean is taken of log10 barriers: {}.",
                parts_b.join("; ")
            ),
            points: pb,
            store: None,
            note,
        },
    )
}

/// Fig 9: correlation of log10 E against shortest path length.
fn hop_correlation(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let mut plot = XyPlot::new(
        "Fig 9: correlation of log10 E against path length",
        "shortest path length (edges)",
        "correlation of log10 E",
    );
    plot.integer_x = true;
    plot.h_lines.push(0.0);
    let mut parts = Vec::new();
    let mut points = 0;
    for (k, net) in nets.iter().enumerate() {
        let nodes: Vec<(i64, Option<f64>)> = net
            .minima
            .iter()
            .map(|m| (m.id, stats::log10_positive(m.energy)))
            .collect();
        let links: Vec<(i64, i64)> = net.edges.iter().map(|e| (e.from_minimum, e.to_minimum)).collect();
        let explored = net.explored();
        let sub_nodes: Vec<(i64, Option<f64>)> = nodes
            .iter()
            .copied()
            .filter(|(id, _)| explored.contains(id))
            .collect();
        let tag = store_tag(nets, k + 1);
        for (subset, nodes, dashed) in [
            ("all minima", &nodes, false),
            ("explored minima only", &sub_nodes, true),
        ] {
            let c = stats::hop_correlation(nodes, &links);
            let pts: Vec<(f64, f64)> = c
                .iter()
                .filter_map(|h| h.correlation.map(|r| (h.hops as f64, r)))
                .collect();
            let pairs: Vec<String> = c.iter().map(|h| format!("{}: {}", h.hops, h.pairs)).collect();
            parts.push(format!(
                "{}{tag}, {subset} ({} nodes): pairs per path length {}",
                net.job.name,
                nodes.len(),
                if pairs.is_empty() {
                    "none".into()
                } else {
                    pairs.join(", ")
                }
            ));
            points += pts.len();
            let mut s = Series::dots(format!("{subset}{tag}"), palette(2 * k + dashed as usize), pts);
            s.line = true;
            s.dashed = dashed;
            s.mark = if dashed { Mark::Triangle } else { Mark::Dot };
            plot.series.push(s);
        }
    }
    if points == 0 {
        out.lack(
            "fig09".into(),
            "Fig 9",
            "Correlation of log10 E against path length",
            "no two minima with a non-zero energy are joined by a path (the network has no edges)".into(),
            "any run that explores at least one minimum (e.g. jobs/demo.json)".into(),
            None,
        );
        return Ok(());
    }
    out.add(
        &plot,
        Meta {
            id: "fig09".into(),
            paper: "Fig 9",
            title: "Energy correlation against path length".into(),
            caption: format!(
                "Pearson correlation of log10 E between every pair of minima at a given shortest-path length \
                 (breadth-first search on the undirected network, several saddles between one pair and self-loops \
                 included), each pair counted both ways. Solid: all minima; dashed: the network of the explored \
                 minima only. Minima with E = 0 carry paths but form no pair; a length whose pairs have no \
                 variance is left out. {}.",
                parts.join("; ")
            ),
            points,
            store: None,
            note: None,
        },
    )
}

/// A random store instead of Fig 4 and 8: its minima are independent draws at depth 0, each
/// with the few minima its own saddles lead to, not a network grown from one start in rings.
fn random_network_note(out: &mut Out<'_>, nets: &[Network], net: &Network, s: usize) {
    let name = &net.job.name;
    let draws = net.draws().count();
    let hydra: Vec<usize> = nets
        .iter()
        .enumerate()
        .filter(|(_, n)| !n.is_random())
        .map(|(k, _)| k + 1)
        .collect();
    out.lack(
        format!("fig04-s{s}"),
        "Fig 4 and 8",
        &format!("Network of the minima ({name})"),
        format!(
            "{name} used random sampling: its {draws} minima drawn from random starts are independent starts at \
             depth 0 ({} explored), and the {} minima their descents reached hang one edge off them; the rings by \
             breadth-first depth from one start describe a hydra network only",
            net.explored_draws().len(),
            net.minima.len() - draws
        ),
        if hydra.is_empty() {
            "report a hydra store together with this one (e.g. of jobs/demo.json or jobs/paper.json); its \
             Fig 4 and 8 are drawn"
                .into()
        } else {
            format!("they are drawn for hydra stores, here for {} (above)", store_list(&hydra))
        },
        Some(s),
    );
}

/// Fig 4 (explored minima) and Fig 8 (every minimum, floppy ones as triangles).
fn network(out: &mut Out<'_>, net: &Network, s: usize) -> Result<()> {
    let explored = net.explored();
    let name = &net.job.name;
    if explored.is_empty() {
        out.lack(
            format!("fig04-s{s}"),
            "Fig 4",
            &format!("Network of the explored minima ({name})"),
            format!("{name} has no explored minimum yet"),
            "hydra-batch run on the store".into(),
            Some(s),
        );
        return network_all(out, net, s);
    }
    let fig4 = NetworkPlot::of(
        net,
        &format!(
            "Fig 4: the network of the {} explored minima ({name})",
            explored.len()
        ),
        |id| explored.contains(&id),
    );
    let n4 = fig4.nodes.len();
    let e4 = fig4.edges.len();
    out.add(
        &fig4,
        Meta {
            id: format!("fig04-s{s}"),
            paper: "Fig 4",
            title: format!("Network of the explored minima ({name})"),
            caption: format!(
                "The {n4} explored minima and the {e4} edges between them (one per saddle: bowed lines when several \
                 saddles join one pair, loops for self-loops); edges out to minima not explored are left out, as in \
                 the paper. The start (red ring) is in the centre, the minima of breadth-first depth d on ring d. \
                 Colour: log10 E (colour bar)."
            ),
            points: n4,
            store: Some(s),
            note: None,
        },
    )?;
    network_all(out, net, s)
}

/// Fig 8: every minimum, floppy ones as triangles.
fn network_all(out: &mut Out<'_>, net: &Network, s: usize) -> Result<()> {
    let name = &net.job.name;
    let fig8 = NetworkPlot::of(net, &format!("Fig 8: every minimum found ({name})"), |_| true);
    let n8 = fig8.nodes.len();
    let e8 = fig8.edges.len();
    let floppy = fig8.nodes.iter().filter(|n| n.label == "floppy").count();
    let unstable = fig8.nodes.iter().filter(|n| n.label == "unstable").count();
    out.add(
        &fig8,
        Meta {
            id: format!("fig08-s{s}"),
            paper: "Fig 8",
            title: format!("Network of every minimum ({name})"),
            caption: format!(
                "All {n8} minima and {e8} edges; rings by breadth-first depth from the start (red ring, centre). \
                 Circles: jammed minima, coloured by log10 E (the colour bar spans the jammed minima; other \
                 energies are clamped to its ends); triangles: floppy minima ({floppy}, numerically zero energy); \
                 squares: unstable minima ({unstable}). Black outline: explored; grey outline: found but not \
                 explored."
            ),
            points: n8,
            store: Some(s),
            note: None,
        },
    )
}

fn filled_state(net: &Network, coords: &[f64], rattlers: &[usize]) -> FilledState {
    let c = net.disks.contacts(coords);
    let rattlers: BTreeSet<usize> = rattlers.iter().copied().collect();
    FilledState {
        coords: coords.to_vec(),
        pairs: c
            .pairs
            .into_iter()
            .filter(|(i, j)| !rattlers.contains(i) && !rattlers.contains(j))
            .collect(),
        walls: c
            .walls
            .into_iter()
            .filter(|(i, _)| !rattlers.contains(i))
            .collect(),
        rattlers,
    }
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn e_text(v: f64) -> String {
    format!("{v:.3e}")
}

/// Drawings of configurations: the start, the lowest- and the highest-energy jammed minimum.
fn configurations(out: &mut Out<'_>, net: &Network, s: usize) -> Result<()> {
    let mut picks: Vec<(&str, &crate::store::MinimumRow)> = Vec::new();
    if let Some(m) = net.first_start() {
        picks.push((
            if net.is_random() {
                "first explored draw"
            } else {
                "start"
            },
            m,
        ));
    }
    let jammed: Vec<_> = net.minima.iter().filter(|m| m.label == "jammed").collect();
    if let Some(m) = jammed.iter().min_by(|a, b| a.energy.total_cmp(&b.energy)) {
        picks.push(("lowest-energy jammed", m));
    }
    if let Some(m) = jammed.iter().max_by(|a, b| a.energy.total_cmp(&b.energy)) {
        picks.push(("highest-energy jammed", m));
    }
    let mut seen = BTreeSet::new();
    picks.retain(|(_, m)| seen.insert(m.id));
    if picks.is_empty() {
        return Ok(());
    }
    let (lx, ly) = net.disks.box_size();
    let panels: Vec<BoxPlot> = picks
        .iter()
        .map(|(what, m)| BoxPlot {
            title: format!("minimum {} ({what}): E = {}", m.id, e_text(m.energy)),
            radii: net.disks.radii().to_vec(),
            box_size: (lx, ly),
            filled: Some(filled_state(net, &m.coords, &m.rattlers)),
            overlays: Vec::new(),
        })
        .collect();
    let described: Vec<String> = picks
        .iter()
        .map(|(what, m)| {
            format!(
                "minimum {} ({what}, {}, E = {}, {} rattlers, depth {})",
                m.id,
                m.label,
                e_text(m.energy),
                m.rattlers.len(),
                m.depth
            )
        })
        .collect();
    let n = panels.len() as u32;
    let row = BoxRow {
        title: format!("Configurations ({})", net.job.name),
        panels,
        footer: "blue: large disks, orange: small disks, grey dashed: rattlers; red lines: contacts \
                 (between non-rattlers, and to the walls)"
            .into(),
        size: (500 * n, 580),
    };
    out.add(
        &row,
        Meta {
            id: format!("config-s{s}"),
            paper: "Fig 1b-c",
            title: format!("Configurations ({})", net.job.name),
            caption: format!(
                "Disks in the box: {}. Numbers are disk indices; red lines join the centres of touching \
                 non-rattler disks, or a centre to the wall it presses on.",
                described.join("; ")
            ),
            points: picks.len(),
            store: Some(s),
            note: None,
        },
    )
}

/// Fig 3: three transitions out of the start (lowest, median and highest barrier).
fn transitions(out: &mut Out<'_>, net: &Network, s: usize) -> Result<()> {
    let Some(start) = net.first_start() else {
        return Ok(());
    };
    // A random store has many starts: its pictures start from the first explored draw.
    let start_name = if net.is_random() {
        "the first explored random minimum"
    } else {
        "the start"
    };
    // Prefer transitions whose path really starts at the start (the near side of the saddle
    // descends back to it), then any to another minimum, then self-loops.
    let out_of_start: Vec<_> = net.edges.iter().filter(|e| e.from_minimum == start.id).collect();
    let mut from_start: Vec<_> = out_of_start
        .iter()
        .copied()
        .filter(|e| e.to_minimum != start.id && e.near_is_start)
        .collect();
    if from_start.is_empty() {
        from_start = out_of_start
            .iter()
            .copied()
            .filter(|e| e.to_minimum != start.id)
            .collect();
    }
    if from_start.is_empty() {
        from_start = out_of_start.clone();
    }
    from_start.sort_by(|a, b| {
        a.barrier_forward
            .total_cmp(&b.barrier_forward)
            .then(a.id.cmp(&b.id))
    });
    let mut picks = Vec::new();
    if let Some(first) = from_start.first() {
        picks.push(*first);
        let mid = from_start[from_start.len() / 2];
        if mid.id != first.id {
            picks.push(mid);
        }
        let last = from_start[from_start.len() - 1];
        if picks.iter().all(|p| p.id != last.id) {
            picks.push(last);
        }
    }
    if picks.is_empty() {
        out.lack(
            format!("fig03-s{s}"),
            "Fig 3",
            "Transitions out of the start",
            format!("the start minimum of {} has no edge", net.job.name),
            "a run that explores the start (hydra-batch run)".into(),
            Some(s),
        );
        return Ok(());
    }
    let (lx, ly) = net.disks.box_size();
    let mut columns = Vec::new();
    let mut described = Vec::new();
    for (k, e) in picks.iter().enumerate() {
        let letter = ["a", "b", "c"][k.min(2)];
        let saddle = net.saddle(e.saddle).expect("checked at load");
        let far = net.minimum(e.to_minimum).expect("checked at load");
        let path = net.edge_path(e.id)?;
        let far_end = path.last().cloned().unwrap_or_else(|| far.coords.clone());
        let config = BoxPlot {
            title: format!(
                "({letter}) edge {}: minimum {} \u{2192} saddle {} \u{2192} minimum {}",
                e.id, e.from_minimum, saddle.id, e.to_minimum
            ),
            radii: net.disks.radii().to_vec(),
            box_size: (lx, ly),
            filled: None,
            overlays: vec![
                Overlay {
                    coords: start.coords.clone(),
                    colour: BLACK,
                    outline: Outline::Solid,
                },
                Overlay {
                    coords: saddle.coords.clone(),
                    colour: RGBColor(30, 90, 220),
                    outline: Outline::Dashed,
                },
                Overlay {
                    coords: far_end,
                    colour: RGBColor(20, 150, 50),
                    outline: Outline::Dotted,
                },
            ],
        };
        let mut energy = XyPlot::new(
            &format!("barrier {}", e_text(e.barrier_forward)),
            "image along the path",
            &format!("E - E(minimum {})", start.id),
        );
        energy.scientific_y = true;
        let pts: Vec<(f64, f64)> = e
            .path_energies
            .iter()
            .enumerate()
            .map(|(i, &v)| (i as f64, v - start.energy))
            .collect();
        let mut line = Series::dots("", BLACK, pts);
        line.line = true;
        energy.series.push(line);
        let top = e
            .path_energies
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, &v)| (i as f64, v - start.energy));
        if let Some(t) = top {
            let mut mark = Series::dots("", RGBColor(30, 90, 220), vec![t]);
            mark.mark = Mark::Cross;
            energy.series.push(mark);
        }
        described.push(format!(
            "({letter}) edge {} to minimum {}: barrier {} forward, {} backward, {} images",
            e.id,
            e.to_minimum,
            e_text(e.barrier_forward),
            e_text(e.barrier_backward),
            e.path_energies.len()
        ));
        columns.push((config, energy));
    }
    let plot = TransitionPlot {
        title: format!(
            "Fig 3: transitions out of {start_name}, minimum {} ({})",
            start.id, net.job.name
        ),
        columns,
        footer: format!(
            "solid black: {start_name}, minimum {}; dashed blue: the saddle; dotted green: the far end of the descent",
            start.id
        ),
    };
    out.add(
        &plot,
        Meta {
            id: format!("fig03-s{s}"),
            paper: "Fig 3",
            title: format!("Transitions out of {start_name} ({})", net.job.name),
            caption: format!(
                "{}Edges out of the start with the lowest, the median and the highest barrier of {} of its {} edges{}. \
                 Top: the start minimum (solid black), the saddle (dashed blue) and the far end of the descent \
                 (dotted green) overlaid. Bottom: the energy along the stored path (edges.path_energies) above \
                 the start's, from the start over the saddle (cross) to the far minimum, against image index \
                 (images equally spaced in arc length; note each panel's own scale). {}.",
                if net.is_random() {
                    format!(
                        "A random store has many starts; here the start is {start_name}, minimum {} (draw {}). ",
                        start.id,
                        start.sample.map_or("-".into(), |d| d.to_string())
                    )
                } else {
                    String::new()
                },
                from_start.len(),
                out_of_start.len(),
                if from_start.iter().all(|e| e.to_minimum == start.id) {
                    " (self-loops: it has no other)"
                } else if from_start.iter().all(|e| e.near_is_start) {
                    " (those to other minima whose saddle descends back to the start on its near side)"
                } else {
                    " (those to other minima)"
                },
                described.join("; ")
            ),
            points: picks.len(),
            store: Some(s),
            note: None,
        },
    )
}

/// One set of transitions of a Fig 7 panel: (log10 outgoing, log10 incoming) barriers.
struct BarrierSet {
    name: String,
    points: Vec<(f64, f64)>,
}

/// What a Fig 7 drawing shows of one set.
struct SetStats {
    n: usize,
    /// Below y = x (uphill: the outgoing barrier is the higher).
    below: usize,
    mean: f64,
}

/// Fig 7: outgoing vs incoming barriers (left) and the histogram of the signed distance from
/// y = x (right), one series per set; the histogram is in counts for one set, in fractions of
/// each set's transitions for several. Means are dashed lines (in the set's colour).
fn symmetry_plot(
    paper: &str,
    which: &str,
    sets: &[BarrierSet],
) -> (SideBySide<XyPlot, HistPlot>, Vec<SetStats>) {
    let many = sets.len() > 1;
    let distances: Vec<Vec<f64>> = sets
        .iter()
        .map(|set| {
            set.points
                .iter()
                .map(|&(x, y)| stats::signed_distance_from_diagonal(x, y))
                .collect()
        })
        .collect();
    let mut scatter = XyPlot::new(
        &format!("{paper}: outgoing vs incoming, {which}"),
        "log10 outgoing barrier (from the explored minimum)",
        "log10 incoming barrier (from the far minimum)",
    );
    scatter.diagonal = true;
    let marks = [Mark::Dot, Mark::Triangle, Mark::Cross];
    for (k, set) in sets.iter().enumerate() {
        let name = if many {
            format!("{}: {}", set.name, set.points.len())
        } else {
            format!("{} transitions", set.points.len())
        };
        let mut series = Series::dots(name, palette(k), set.points.clone());
        series.mark = marks[k % marks.len()];
        scatter.series.push(series);
    }
    let all: Vec<f64> = distances.iter().flatten().copied().collect();
    let width = {
        let r = span(all.iter().copied(), 0.0);
        let w = (r.end - r.start) / 20.0;
        if w > 0.0 {
            // A round width: 1, 2 or 5 times a power of ten.
            let p = 10f64.powf(w.log10().floor());
            [1.0, 2.0, 5.0, 10.0]
                .into_iter()
                .map(|m| m * p)
                .find(|v| *v >= w)
                .unwrap_or(w)
        } else {
            0.1
        }
    };
    let edges = stats::aligned_edges(&all, width);
    let mut hist = HistPlot::new(
        &format!("{paper}: signed distance from y = x"),
        "(incoming - outgoing) / sqrt 2 in log10; < 0: below y = x",
        if many {
            "fraction of transitions"
        } else {
            "transitions"
        },
    );
    hist.v_lines.push((0.0, false, BLACK));
    let mut out = Vec::new();
    for (k, (set, d)) in sets.iter().zip(&distances).enumerate() {
        let mean = stats::mean_error(d).map(|m| m.mean).unwrap_or(0.0);
        let h = stats::histogram(d, &edges);
        hist.bars.push(Bars {
            name: if many { set.name.clone() } else { String::new() },
            colour: palette(k),
            heights: if many {
                h.frequencies()
            } else {
                h.counts.iter().map(|&c| c as f64).collect()
            },
            histogram: h,
        });
        if !d.is_empty() {
            let colour = if many { palette(k) } else { RGBColor(200, 30, 30) };
            hist.v_lines.push((mean, true, colour));
        }
        out.push(SetStats {
            n: d.len(),
            below: d.iter().filter(|v| **v < 0.0).count(),
            mean,
        });
    }
    (SideBySide(scatter, hist, (1400, 640)), out)
}

/// An edge's ends and its (log10 forward, log10 backward) barriers.
type LogBarrier = (i64, i64, (f64, f64));

/// The [`LogBarrier`] of each edge with two positive barriers, and how many edges were left out.
fn log_barriers(net: &Network) -> (Vec<LogBarrier>, usize) {
    let all: Vec<LogBarrier> = net
        .edges
        .iter()
        .filter_map(|e| {
            let x = stats::log10_positive(e.barrier_forward)?;
            let y = stats::log10_positive(e.barrier_backward)?;
            Some((e.from_minimum, e.to_minimum, (x, y)))
        })
        .collect();
    let dropped = net.edges.len() - all.len();
    (all, dropped)
}

/// Fig 7a-b: outgoing vs incoming barriers of the transitions out of the independent minima:
/// the explored random draws of every random store, one series per store (the paper's three
/// parameter sets on the same 25 minima).
fn random_barrier_symmetry(out: &mut Out<'_>, nets: &[Network]) -> Result<()> {
    let title = "Outgoing vs incoming barriers of independent (random) minima";
    let randoms = random_stores(nets);
    if randoms.is_empty() {
        out.lack(
            "fig07ab".into(),
            "Fig 7a-b",
            title,
            random_missing("Fig 7a-b"),
            random_produce(nets),
            None,
        );
        return Ok(());
    }
    let mut sets = Vec::new();
    let mut described = Vec::new();
    for (s, net) in &randoms {
        let independent = net.explored_draws();
        let (all, _) = log_barriers(net);
        let out_of: Vec<_> = net
            .edges
            .iter()
            .filter(|e| independent.contains(&e.from_minimum))
            .collect();
        let points: Vec<(f64, f64)> = all
            .iter()
            .filter(|(from, _, _)| independent.contains(from))
            .map(|p| p.2)
            .collect();
        let dropped = out_of.len() - points.len();
        described.push((*s, net, independent.len(), out_of.len(), dropped));
        sets.push(BarrierSet {
            name: format!("{}{}", net.label(), store_tag(nets, *s)),
            points,
        });
    }
    let points: usize = sets.iter().map(|s| s.points.len()).sum();
    if points == 0 {
        let stores: Vec<usize> = randoms.iter().map(|r| r.0).collect();
        out.lack(
            "fig07ab".into(),
            "Fig 7a-b",
            title,
            format!(
                "the random {} have no edge with two positive barriers out of an explored minimum yet",
                store_list(&stores)
            ),
            "hydra-batch run (or resume) on the random store(s): the first explored_minima jammed draws are explored"
                .into(),
            None,
        );
        return Ok(());
    }
    let (plot, st) = symmetry_plot("Fig 7a-b", "independent minima", &sets);
    let parts: Vec<String> = described
        .iter()
        .zip(&st)
        .map(|((s, net, independent, edges, dropped), st)| {
            format!(
                "{} [store {s}]: {} transitions out of {independent} explored random minima ({edges} edges{}), \
                 {} of them below y = x, mean distance {:.3}",
                net.label(),
                st.n,
                if *dropped > 0 {
                    format!(", {dropped} with a non-positive barrier not shown")
                } else {
                    String::new()
                },
                st.below,
                st.mean
            )
        })
        .collect();
    out.add(
        &plot,
        Meta {
            id: "fig07ab".into(),
            paper: "Fig 7a-b",
            title: title.into(),
            caption: format!(
                "Left: for each transition out of an explored minimum drawn from a random start (each explored \
                 independently; the minima its saddles lead to are stored but never explored), log10 of the barrier \
                 out of it (barrier_forward) against log10 of the barrier back from the far minimum \
                 (barrier_backward); self-loops lie on y = x. Right: histogram of the signed distance from y = x \
                 (negative: below the line, the outgoing barrier is the higher one, the transition leads uphill); \
                 solid line at 0, dashed at the mean{}. The paper finds these transitions biased towards higher \
                 outgoing barriers, unlike the hydra sample (Fig 7c-f, drawn for hydra stores). {}.",
                if sets.len() > 1 {
                    " of each store (its colour); fractions of each store's transitions"
                } else {
                    ""
                },
                parts.join("; ")
            ),
            points,
            store: None,
            note: None,
        },
    )
}

/// Fig 7c-d (all edges) or 7e-f (edges between explored minima): outgoing vs incoming barriers
/// and the histogram of the signed distance from y = x.
fn barrier_symmetry(out: &mut Out<'_>, net: &Network, s: usize, explored_only: bool) -> Result<()> {
    let (all, dropped) = log_barriers(net);
    let pairs = if explored_only {
        stats::both_ends(&all, &net.explored())
    } else {
        all
    };
    let (id, paper, which, none) = if explored_only {
        (
            format!("fig07ef-s{s}"),
            "Fig 7e-f",
            "edges between explored minima",
            "no edge between two explored minima",
        )
    } else {
        (format!("fig07cd-s{s}"), "Fig 7c-d", "all edges", "no edge")
    };
    let name = &net.job.name;
    if pairs.is_empty() {
        out.lack(
            id,
            paper,
            &format!("Outgoing vs incoming barriers, {which}"),
            format!("{name} has {none} with two positive barriers"),
            "a longer run, e.g. jobs/demo.json".into(),
            Some(s),
        );
        return Ok(());
    }
    let set = BarrierSet {
        name: net.label(),
        points: pairs.iter().map(|p| p.2).collect(),
    };
    let (plot, st) = symmetry_plot(paper, which, std::slice::from_ref(&set));
    let SetStats { n, below, mean } = st[0];
    out.add(
        &plot,
        Meta {
            id,
            paper,
            title: format!("Outgoing vs incoming barriers, {which} ({name})"),
            caption: format!(
                "Left: for each of {n} transitions ({which}{}), log10 of the barrier out of the explored minimum \
                 that found it (barrier_forward) against log10 of the barrier back from the other side \
                 (barrier_backward); self-loops lie on y = x. Right: histogram of the signed distance from y = x \
                 ({below} of {n} below the line, i.e. uphill transitions); solid line at 0, dashed at the mean \
                 {mean:.3}.{}",
                if explored_only {
                    ": the far minimum is explored too, which removes the periphery"
                } else {
                    ""
                },
                if dropped > 0 {
                    format!(" {dropped} edges with a non-positive barrier are not shown.")
                } else {
                    String::new()
                }
            ),
            points: n,
            store: Some(s),
            note: None,
        },
    )
}

/// Fig 10: histograms of outgoing barriers grouped by log10 E of the starting minimum.
fn barriers_by_energy(out: &mut Out<'_>, net: &Network, s: usize) -> Result<()> {
    let samples: Vec<(i64, f64, f64)> = net
        .edges
        .iter()
        .filter_map(|e| {
            Some((
                e.from_minimum,
                net.log10_energy(e.from_minimum)?,
                stats::log10_positive(e.barrier_forward)?,
            ))
        })
        .collect();
    let name = &net.job.name;
    if samples.is_empty() {
        out.lack(
            format!("fig10-s{s}"),
            "Fig 10",
            "Outgoing barriers by the energy of the starting minimum",
            format!("{name} has no edge with a positive barrier out of a minimum with E > 0"),
            "any run that explores at least one jammed minimum (e.g. jobs/demo.json)".into(),
            Some(s),
        );
        return Ok(());
    }
    let barriers: Vec<f64> = samples.iter().map(|x| x.2).collect();
    let edges = stats::aligned_edges(&barriers, 0.25);
    let groups = stats::barrier_histograms_by_energy(&samples, 1.0, &edges);
    let x_range = span(edges.iter().copied().chain(groups.iter().map(|g| g.centre)), 0.02);
    let panels: Vec<HistPlot> = groups
        .iter()
        .rev()
        .map(|g| {
            let mut p = HistPlot::new(
                &format!(
                    "log10 E \u{2248} {:.0}: {}, {}",
                    g.centre,
                    plural(g.minima, "minimum", "minima"),
                    plural(g.histogram.total() as usize, "barrier", "barriers")
                ),
                "log10 outgoing barrier",
                "frequency",
            );
            p.bars.push(Bars {
                name: String::new(),
                colour: palette(0),
                heights: g.histogram.frequencies(),
                histogram: g.histogram.clone(),
            });
            p.v_lines.push((g.centre, true, RGBColor(200, 30, 30)));
            p.x_range = Some(x_range.clone());
            p.title_size = 16;
            p.legend = false;
            p
        })
        .collect();
    let cols = if panels.len() > 3 { 2 } else { 1 };
    let rows = panels.len().div_ceil(cols) as u32;
    let plot = Grid {
        title: format!("Fig 10: outgoing barriers by log10 E of the starting minimum ({name})"),
        cols,
        size: (if cols == 2 { 1300 } else { 900 }, 60 + 280 * rows.max(1)),
        panels,
    };
    let summary: Vec<String> = groups
        .iter()
        .map(|g| format!("{:.0}: {}", g.centre, g.histogram.total()))
        .collect();
    out.add(
        &plot,
        Meta {
            id: format!("fig10-s{s}"),
            paper: "Fig 10",
            title: format!("Outgoing barriers by minimum energy ({name})"),
            caption: format!(
                "Histograms (bins of 0.25 in log10) of the {} outgoing barriers (barrier_forward of every edge) \
                 grouped by log10 E of the minimum they start from, in bins of width 1 centred on the integer in \
                 each panel's title; frequencies sum to 1 in each panel. The dashed red line marks the group's \
                 centre: the paper finds the barrier mode near the minimum's own energy. Barriers per group: {}.",
                samples.len(),
                summary.join(", ")
            ),
            points: samples.len(),
            store: Some(s),
            note: None,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_font_registers() {
        register_font().unwrap();
    }

    #[test]
    fn span_pads_and_handles_degenerate_ranges() {
        assert_eq!(span([0.0, 10.0], 0.1), -1.0..11.0);
        assert_eq!(span([3.0, 3.0], 0.1), 2.5..3.5);
        assert_eq!(span(std::iter::empty(), 0.1), 0.0..1.0);
        assert_eq!(span([f64::NAN, 1.0, 2.0], 0.0), 1.0..2.0);
    }

    #[test]
    fn a_plot_renders_to_svg_and_png_without_system_fonts() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = XyPlot::new("title", "x", "y");
        p.series
            .push(Series::dots("s", palette(0), vec![(0.0, 1.0), (1.0, 2.0)]));
        let (svg, png) = render(&p, dir.path(), "t").unwrap();
        assert_eq!((svg.as_str(), png.as_str()), ("figures/t.svg", "figures/t.png"));
        let text = std::fs::read_to_string(dir.path().join("t.svg")).unwrap();
        assert!(text.contains("<svg") && text.contains("title"));
        let bytes = std::fs::read(dir.path().join("t.png")).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }
}
