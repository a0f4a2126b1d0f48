//! Line-chart figures written as PNG and SVG (pure-Rust rendering with plotters).
//!
//! Text is rendered with an embedded DejaVu Sans (via plotters' `ab_glyph`
//! feature), so PNG output needs no fontconfig/freetype on the host. SVG
//! output names the `sans-serif` family and leaves glyphs to the viewer.

use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::register_font;

/// Pixel size of the PNG (and the SVG canvas).
pub const WIDTH: u32 = 1200;
/// Pixel size of the PNG (and the SVG canvas).
pub const HEIGHT: u32 = 750;
/// Pixel height of a figure with a zoom panel below the main chart.
pub const HEIGHT_WITH_ZOOM: u32 = 1250;

static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// plotters' default family for mesh and legend text; registering the
/// embedded font under this name covers every text element.
const FONT: &str = "sans-serif";

const TITLE_SIZE: f64 = 34.0;
const AXIS_DESC_SIZE: f64 = 24.0;
const TICK_SIZE: f64 = 18.0;
const LEGEND_SIZE: f64 = 20.0;
const N_X_LABELS: usize = 12;
const N_Y_LABELS: usize = 10;
const LINE_WIDTH: u32 = 2;
const DASH_LEN: u32 = 12;
const DASH_GAP: u32 = 7;
const LEGEND_SAMPLE_LEN: i32 = 44;
const LEGEND_SAMPLE_GAP: i32 = 16;
/// Consecutive points closer than this (in pixels) are merged before stroking.
const MIN_POINT_SPACING_PX: i32 = 3;

/// Colour-blind-friendly, print-readable colours; [`LineStyle::color`]
/// indexes this list (modulo its length).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0x1f, 0x3a, 0x93), // dark blue
    RGBColor(0xe6, 0x4a, 0x19), // orange-red
    RGBColor(0x2e, 0x8b, 0x3e), // green
    RGBColor(0x7b, 0x3f, 0xa0), // purple
    RGBColor(0x00, 0x8b, 0x8b), // teal
    RGBColor(0xb8, 0x86, 0x0b), // dark gold
    RGBColor(0xc2, 0x18, 0x5b), // magenta
    RGBColor(0x55, 0x55, 0x55), // grey
];

/// Stroke pattern of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinePattern {
    /// A continuous line.
    #[default]
    Solid,
    /// Dashes of 12 px with gaps of 7 px.
    Dashed,
}

/// How a series is stroked: a pattern plus an index into the built-in palette.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LineStyle {
    /// Solid or dashed.
    pub pattern: LinePattern,
    /// Index into the palette (0 = dark blue, 1 = orange-red, 2 = green, ...);
    /// wraps around.
    pub color: usize,
}

impl LineStyle {
    /// A solid line in palette colour `color`.
    pub const fn solid(color: usize) -> Self {
        Self {
            pattern: LinePattern::Solid,
            color,
        }
    }

    /// A dashed line in palette colour `color`.
    pub const fn dashed(color: usize) -> Self {
        Self {
            pattern: LinePattern::Dashed,
            color,
        }
    }
}

/// One line of a figure. `x` and `y` must have the same length; points where
/// either coordinate is NaN or infinite are skipped (the line is broken there).
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text; an empty label leaves the series out of the legend.
    pub label: &'a str,
    /// Abscissae.
    pub x: &'a [f64],
    /// Ordinates.
    pub y: &'a [f64],
    /// Stroke.
    pub style: LineStyle,
}

/// A line chart: title, axis labels (with units, e.g. `"t [s]"`) and series.
#[derive(Debug, Clone)]
pub struct Figure<'a> {
    /// Title above the chart.
    pub title: &'a str,
    /// X axis label with unit.
    pub x_label: &'a str,
    /// Y axis label with unit.
    pub y_label: &'a str,
    /// The lines, drawn in order.
    pub series: Vec<Series<'a>>,
    /// An x window (x0, x1) drawn again, magnified, in a panel below the main chart, with that
    /// panel's title: fast vibrations over a long run are unreadable at full scale.
    pub zoom: Option<(f64, f64, &'a str)>,
}

/// Why a figure could not be drawn or written; every message names the file.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the variants' fields are named by their messages
pub enum FigureError {
    #[error(
        "cannot plot figure {}.png/.svg: series {label:?} has {x_len} x values but {y_len} y values",
        stem.display()
    )]
    LengthMismatch {
        stem: PathBuf,
        label: String,
        x_len: usize,
        y_len: usize,
    },
    #[error(
        "cannot plot figure {}.png/.svg: no finite data points (series empty or all NaN/inf)",
        stem.display()
    )]
    NoFiniteData { stem: PathBuf },
    #[error(
        "cannot plot figure {}.png/.svg: data range too large to plot",
        stem.display()
    )]
    RangeOverflow { stem: PathBuf },
    #[error("cannot render {}: embedded font could not be loaded", path.display())]
    Font { path: PathBuf },
    #[error("cannot render {}: {message}", path.display())]
    Render { path: PathBuf, message: String },
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
}

impl Figure<'_> {
    /// Renders the figure and writes `<stem>.png` (1200x750) and `<stem>.svg`.
    ///
    /// The extensions are appended, so a stem like `out/run.v2` yields
    /// `out/run.v2.png`. Each file is written to a temporary name in the same
    /// directory and renamed over the final name, so a reader never sees a
    /// partial file. Both images are fully rendered in memory before either
    /// file is touched; invalid data (length mismatch, no finite point)
    /// returns an error without creating any file.
    pub fn write_png_and_svg(&self, stem: &Path) -> Result<(), FigureError> {
        let (scene, size) = self.scene(stem)?;
        render_and_write(stem, size, &scene)
    }

    /// The figure as SVG text (1200x750 pixels, or taller with the zoom panel), written nowhere:
    /// for pages that inline it. `stem` names the figure in errors.
    pub fn svg(&self, stem: &Path) -> Result<String, FigureError> {
        let (scene, size) = self.scene(stem)?;
        let path = append_extension(stem, "svg");
        // The layout measures text with the embedded font.
        if !ensure_font_registered() {
            return Err(FigureError::Font { path });
        }
        render_svg(&path, size, &scene)
    }

    /// The scene to draw and its size in pixels.
    fn scene(&self, stem: &Path) -> Result<(FigureScene<'_, '_>, (u32, u32)), FigureError> {
        let data = self.prepare(stem, None)?;
        // A zoom window without data is left out rather than failing the figure.
        let zoom = self.zoom.and_then(|(x0, x1, title)| {
            self.prepare(stem, Some((x0, x1)))
                .ok()
                .map(|d| (title.to_string(), d))
        });
        let height = if zoom.is_some() {
            HEIGHT_WITH_ZOOM
        } else {
            HEIGHT
        };
        let scene = FigureScene {
            figure: self,
            data,
            zoom,
        };
        Ok((scene, (WIDTH, height)))
    }

    fn prepare(&self, stem: &Path, window: Option<(f64, f64)>) -> Result<Prepared, FigureError> {
        let mut runs = Vec::with_capacity(self.series.len());
        let mut x_ext = Extent::default();
        let mut y_ext = Extent::default();
        for s in &self.series {
            if s.x.len() != s.y.len() {
                return Err(FigureError::LengthMismatch {
                    stem: stem.to_owned(),
                    label: s.label.to_owned(),
                    x_len: s.x.len(),
                    y_len: s.y.len(),
                });
            }
            let mut series_runs: Vec<Vec<(f64, f64)>> = Vec::new();
            let mut current = Vec::new();
            for (&x, &y) in s.x.iter().zip(s.y) {
                let inside = window.is_none_or(|(a, b)| x >= a && x <= b);
                if !inside {
                    continue;
                }
                if x.is_finite() && y.is_finite() {
                    x_ext.add(x);
                    y_ext.add(y);
                    current.push((x, y));
                } else if !current.is_empty() {
                    series_runs.push(std::mem::take(&mut current));
                }
            }
            if !current.is_empty() {
                series_runs.push(current);
            }
            runs.push(series_runs);
        }
        let (Some(x), Some(y)) = (x_ext.range(0.0), y_ext.range(0.05)) else {
            return Err(FigureError::NoFiniteData {
                stem: stem.to_owned(),
            });
        };
        if !(x.1 - x.0).is_finite() || !(y.1 - y.0).is_finite() {
            return Err(FigureError::RangeOverflow {
                stem: stem.to_owned(),
            });
        }
        Ok(Prepared {
            runs,
            x_fmt: TickFormat::new(x, N_X_LABELS),
            y_fmt: TickFormat::new(y, N_Y_LABELS),
            x,
            y,
        })
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        data: &Prepared,
        title: &str,
        legend_dy: i32,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let tick_font = (FONT, TICK_SIZE).into_font();
        let widest_y_tick = data
            .y_fmt
            .ticks
            .iter()
            .map(|&v| {
                tick_font
                    .box_size(&data.y_fmt.format(v))
                    .map_or(0, |(w, _)| w)
            })
            .max()
            .unwrap_or(0);
        // tick labels + tick marks + rotated axis description + gaps
        let y_area = widest_y_tick + AXIS_DESC_SIZE as u32 + 40;

        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, TITLE_SIZE))
            .margin(20)
            .margin_right(36)
            .x_label_area_size(72)
            .y_label_area_size(y_area)
            .build_cartesian_2d(data.x.0..data.x.1, data.y.0..data.y.1)?;

        let x_formatter = |v: &f64| data.x_fmt.format(*v);
        let y_formatter = |v: &f64| data.y_fmt.format(*v);
        chart
            .configure_mesh()
            .x_labels(N_X_LABELS)
            .y_labels(N_Y_LABELS)
            .x_label_formatter(&x_formatter)
            .y_label_formatter(&y_formatter)
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .axis_desc_style((FONT, AXIS_DESC_SIZE))
            .label_style((FONT, TICK_SIZE))
            .bold_line_style(RGBColor(205, 205, 205))
            .light_line_style(RGBColor(240, 240, 240))
            .max_light_lines(4)
            .axis_style(RGBColor(60, 60, 60))
            .draw()?;

        let mut any_label = false;
        for (series, runs) in self.series.iter().zip(&data.runs) {
            let color = PALETTE[series.style.color % PALETTE.len()];
            let shape = ShapeStyle {
                color: color.to_rgba(),
                filled: false,
                stroke_width: LINE_WIDTH,
            };
            let dashed = series.style.pattern == LinePattern::Dashed;
            // Always draw at least one (possibly empty) run so that the legend
            // entry exists even if this series has no finite point.
            let empty = [Vec::new()];
            let runs: &[Vec<(f64, f64)>] = if runs.is_empty() { &empty } else { runs };
            for (i, run) in runs.iter().enumerate() {
                let points = thin_in_pixels(run, |p| chart.backend_coord(p));
                let anno = if dashed {
                    chart.draw_series(DashedLineSeries::new(points, DASH_LEN, DASH_GAP, shape))?
                } else {
                    chart.draw_series(LineSeries::new(points, shape))?
                };
                if i > 0 || series.label.is_empty() {
                    continue;
                }
                any_label = true;
                anno.label(series.label);
                if dashed {
                    anno.legend(move |(x, y)| {
                        let y = y + legend_dy;
                        DashedPathElement::new(
                            [(x, y), (x + LEGEND_SAMPLE_LEN, y)],
                            DASH_LEN,
                            DASH_GAP,
                            shape,
                        )
                    });
                } else {
                    anno.legend(move |(x, y)| {
                        let y = y + legend_dy;
                        PathElement::new([(x, y), (x + LEGEND_SAMPLE_LEN, y)], shape)
                    });
                }
            }
        }

        if any_label {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .legend_area_size(LEGEND_SAMPLE_LEN + LEGEND_SAMPLE_GAP)
                .margin(12)
                .label_font((FONT, LEGEND_SIZE))
                .background_style(WHITE.mix(0.8))
                .border_style(RGBColor(120, 120, 120))
                .draw()?;
        }

        Ok(())
    }
}

/// Several line charts in a grid of `columns` columns, written as one `<stem>.png` and
/// `<stem>.svg`; each panel is `panel` pixels (width, height). With `equal_aspect` one metre
/// is as long on both axes (for drawings of the arm).
pub fn write_panels(
    stem: &Path,
    panels: &[Figure<'_>],
    columns: usize,
    panel: (u32, u32),
    equal_aspect: bool,
) -> Result<(), FigureError> {
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let size = (panel.0 * columns as u32, panel.1 * rows as u32);
    let mut data = Vec::with_capacity(panels.len());
    for f in panels {
        let mut d = f.prepare(stem, None)?;
        if equal_aspect {
            // Plot area: the panel less the label areas and margins used by `draw`.
            let w = panel.0 as f64 - 150.0;
            let h = panel.1 as f64 - 150.0;
            let (dx, dy) = (d.x.1 - d.x.0, d.y.1 - d.y.0);
            if dx / w > dy / h {
                let extra = dx / w * h - dy;
                d.y = (d.y.0 - extra / 2.0, d.y.1 + extra / 2.0);
            } else {
                let extra = dy / h * w - dx;
                d.x = (d.x.0 - extra / 2.0, d.x.1 + extra / 2.0);
            }
            d.x_fmt = TickFormat::new(d.x, N_X_LABELS);
            d.y_fmt = TickFormat::new(d.y, N_Y_LABELS);
        }
        data.push(d);
    }
    let scene = PanelGrid {
        panels,
        data,
        rows,
        columns,
    };
    render_and_write(stem, size, &scene)
}

/// Line charts in a grid, each in its own sub-area.
struct PanelGrid<'f, 'a> {
    panels: &'f [Figure<'a>],
    data: Vec<Prepared>,
    rows: usize,
    columns: usize,
}

impl Scene for PanelGrid<'_, '_> {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        legend_dy: i32,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let areas = root.split_evenly((self.rows, self.columns));
        for ((f, d), area) in self.panels.iter().zip(&self.data).zip(areas.iter()) {
            f.draw(area, d, f.title, legend_dy)?;
        }
        root.present()
    }
}

/// A colour map of values on a regular grid.
#[derive(Debug, Clone)]
pub struct HeatMap<'a> {
    /// Title above the map.
    pub title: &'a str,
    /// X axis label with unit.
    pub x_label: &'a str,
    /// Y axis label with unit.
    pub y_label: &'a str,
    /// Label of the colour bar with unit.
    pub value_label: &'a str,
    /// Cell centres along x, increasing.
    pub x: &'a [f64],
    /// Cell centres along y, increasing.
    pub y: &'a [f64],
    /// Values, `values[iy * x.len() + ix]`; non-finite cells are drawn grey.
    pub values: &'a [f64],
}

/// Viridis-like colour for t in [0, 1] (five anchor colours, linear in between).
fn viridis(t: f64) -> RGBColor {
    const ANCHORS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |u: f64, v: f64| (u + (v - u) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Cell edges from centres (half-way between neighbours, extrapolated at the ends).
fn edges(c: &[f64]) -> Vec<f64> {
    let n = c.len();
    if n == 1 {
        return vec![c[0] - 0.5, c[0] + 0.5];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(c[0] - 0.5 * (c[1] - c[0]));
    for i in 0..n - 1 {
        e.push(0.5 * (c[i] + c[i + 1]));
    }
    e.push(c[n - 1] + 0.5 * (c[n - 1] - c[n - 2]));
    e
}

/// Heat maps side by side, each with its colour bar, as `<stem>.png` and `<stem>.svg`.
pub fn write_heatmaps(stem: &Path, maps: &[HeatMap<'_>]) -> Result<(), FigureError> {
    for m in maps {
        if m.x.is_empty() || m.y.is_empty() || m.values.len() != m.x.len() * m.y.len() {
            return Err(FigureError::LengthMismatch {
                stem: stem.to_owned(),
                label: m.title.to_owned(),
                x_len: m.x.len() * m.y.len(),
                y_len: m.values.len(),
            });
        }
        if !m.values.iter().any(|v| v.is_finite()) {
            return Err(FigureError::NoFiniteData {
                stem: stem.to_owned(),
            });
        }
    }
    let size = (900 * maps.len().max(1) as u32, 800);
    render_and_write(stem, size, &HeatMaps(maps))
}

/// Heat maps side by side.
struct HeatMaps<'f, 'a>(&'f [HeatMap<'a>]);

impl Scene for HeatMaps<'_, '_> {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _legend_dy: i32,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let maps = self.0;
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, maps.len().max(1)));
        for (m, area) in maps.iter().zip(areas.iter()) {
            let (plot, bar) = area.split_horizontally(area.dim_in_pixel().0 - 170);
            let (xe, ye) = (edges(m.x), edges(m.y));
            let finite = m.values.iter().copied().filter(|v| v.is_finite());
            let lo = finite.clone().fold(f64::INFINITY, f64::min);
            let hi = finite.fold(f64::NEG_INFINITY, f64::max);
            let span = if hi > lo { hi - lo } else { 1.0 };
            let mut chart = ChartBuilder::on(&plot)
                .caption(m.title, (FONT, 28.0))
                .margin(20)
                .x_label_area_size(70)
                .y_label_area_size(90)
                .build_cartesian_2d(xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1])?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(m.x_label)
                .y_desc(m.y_label)
                .axis_desc_style((FONT, AXIS_DESC_SIZE))
                .label_style((FONT, TICK_SIZE))
                .draw()?;
            let nx = m.x.len();
            chart.draw_series((0..m.values.len()).map(|k| {
                let (ix, iy) = (k % nx, k / nx);
                let v = m.values[k];
                let color = if v.is_finite() {
                    viridis((v - lo) / span)
                } else {
                    RGBColor(200, 200, 200)
                };
                Rectangle::new([(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])], color.filled())
            }))?;
            let mut colorbar = ChartBuilder::on(&bar)
                .caption(m.value_label, (FONT, 20.0))
                .margin_top(20)
                .margin_bottom(90)
                .margin_right(10)
                .y_label_area_size(0)
                .right_y_label_area_size(90)
                .build_cartesian_2d(0.0..1.0, lo..(lo + span))?;
            let bar_fmt = TickFormat::new((lo, lo + span), 8);
            let fmt = |v: &f64| bar_fmt.format(*v);
            colorbar
                .configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .y_labels(8)
                .y_label_formatter(&fmt)
                .label_style((FONT, TICK_SIZE))
                .draw()?;
            let steps = 100;
            colorbar.draw_series((0..steps).map(|i| {
                let a = lo + span * i as f64 / steps as f64;
                let b = lo + span * (i + 1) as f64 / steps as f64;
                Rectangle::new(
                    [(0.0, a), (1.0, b)],
                    viridis(i as f64 / steps as f64).filled(),
                )
            }))?;
        }
        root.present()
    }
}

/// Something that draws itself on any plotters backend (bitmap or SVG).
trait Scene {
    /// Draw everything on `root`, background and `present` included; `legend_dy` corrects the
    /// legend samples of the bitmap backend.
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        legend_dy: i32,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// Render `scene` at `size` pixels and write `<stem>.png` and `<stem>.svg`: both images are
/// rendered in memory first, then each file goes to a temporary name and is renamed.
fn render_and_write(stem: &Path, size: (u32, u32), scene: &impl Scene) -> Result<(), FigureError> {
    let png_path = append_extension(stem, "png");
    let svg_path = append_extension(stem, "svg");
    if !ensure_font_registered() {
        return Err(FigureError::Font { path: png_path });
    }
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        // `with_buffer` keeps plotters from touching the file system
        // (a file-backed BitMapBackend also saves itself on drop).
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        scene
            .draw_on(&root, bitmap_legend_dy(LEGEND_SIZE))
            .map_err(|e| render_error(&png_path, e))?;
    }
    let png = encode_png(&rgb, size).map_err(|e| FigureError::Render {
        path: png_path.clone(),
        message: format!("PNG encoding failed: {e}"),
    })?;
    let svg = render_svg(&svg_path, size, scene)?;
    write_atomically(&png_path, &png)?;
    write_atomically(&svg_path, svg.as_bytes())?;
    Ok(())
}

/// Render `scene` at `size` pixels as SVG text; `path` names it in errors.
fn render_svg(path: &Path, size: (u32, u32), scene: &impl Scene) -> Result<String, FigureError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        scene.draw_on(&root, 0).map_err(|e| render_error(path, e))?;
    }
    Ok(svg)
}

/// A line chart with its optional zoom panel below.
struct FigureScene<'f, 'a> {
    figure: &'f Figure<'a>,
    data: Prepared,
    zoom: Option<(String, Prepared)>,
}

impl Scene for FigureScene<'_, '_> {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        legend_dy: i32,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let f = self.figure;
        root.fill(&WHITE)?;
        match &self.zoom {
            None => f.draw(root, &self.data, f.title, legend_dy)?,
            Some((title, zoomed)) => {
                let (top, bottom) = root.split_vertically(HEIGHT);
                f.draw(&top, &self.data, f.title, legend_dy)?;
                f.draw(&bottom, zoomed, title, legend_dy)?;
            }
        }
        root.present()
    }
}

struct Prepared {
    /// Per series, the runs of consecutive finite points.
    runs: Vec<Vec<Vec<(f64, f64)>>>,
    x: (f64, f64),
    y: (f64, f64),
    x_fmt: TickFormat,
    y_fmt: TickFormat,
}

/// Drops points that land within [`MIN_POINT_SPACING_PX`] of the previously
/// kept point (always keeping the first and last). Thick bitmap polylines made
/// of many sub-pixel segments come out lumpy; this evens them out and keeps
/// the SVG small.
fn thin_in_pixels(
    run: &[(f64, f64)],
    to_px: impl Fn(&(f64, f64)) -> (i32, i32),
) -> Vec<(f64, f64)> {
    let mut kept: Vec<(f64, f64)> = Vec::with_capacity(run.len());
    let mut last_px = None;
    for (i, p) in run.iter().enumerate() {
        let px = to_px(p);
        let far_enough = last_px.is_none_or(|(lx, ly): (i32, i32)| {
            let (dx, dy) = (px.0 - lx, px.1 - ly);
            dx * dx + dy * dy >= MIN_POINT_SPACING_PX * MIN_POINT_SPACING_PX
        });
        if far_enough || i + 1 == run.len() {
            kept.push(*p);
            last_px = Some(px);
        }
    }
    kept
}

#[derive(Default)]
struct Extent(Option<(f64, f64)>);

impl Extent {
    fn add(&mut self, v: f64) {
        self.0 = Some(match self.0 {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }

    /// The extent widened by `margin` (a fraction of its span) on each side;
    /// a zero-width extent is widened to a visible range around its value.
    fn range(&self, margin: f64) -> Option<(f64, f64)> {
        let (lo, hi) = self.0?;
        let span = hi - lo;
        let pad = if span > 0.0 {
            span * margin
        } else if lo != 0.0 {
            lo.abs() * 0.05
        } else {
            1.0
        };
        Some((lo - pad, hi + pad))
    }
}

/// Tick label format for one axis, chosen from the ticks plotters will draw:
/// fixed-point with just enough decimals for the tick step, or, when the
/// largest |tick| is below 1e-3 or above 1e5, a mantissa with a common
/// exponent for the whole axis ("1.2e-4", "0.8e-4", "0").
struct TickFormat {
    ticks: Vec<f64>,
    /// Common exponent for scientific notation, `None` for fixed-point.
    exponent: Option<i32>,
    /// Decimals of the fixed-point value or of the mantissa.
    decimals: usize,
    /// Values smaller than this in magnitude are printed as zero.
    zero_eps: f64,
}

impl TickFormat {
    fn new((lo, hi): (f64, f64), n_labels: usize) -> Self {
        // Same call the mesh makes for its labelled (bold) lines.
        let ticks = RangedCoordf64::from(lo..hi).key_points(n_labels);
        let step = ticks
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(f64::INFINITY, f64::min);
        let step = if step.is_finite() && step > 0.0 {
            step
        } else {
            (hi - lo).abs().max(f64::MIN_POSITIVE)
        };
        let max_abs = ticks.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let exponent = (max_abs > 0.0 && !(1e-3..=1e5).contains(&max_abs))
            .then(|| max_abs.log10().floor() as i32);
        let scale = exponent.map_or(1.0, |e| 10f64.powi(e));
        let tol = step / scale * 1e-6;
        let decimals = (0..=12)
            .find(|&d| {
                let p = 10f64.powi(d as i32);
                ticks.iter().all(|v| {
                    let m = v / scale;
                    ((m * p).round() / p - m).abs() <= tol
                })
            })
            .unwrap_or(12);
        Self {
            ticks,
            exponent,
            decimals,
            zero_eps: step * 1e-9,
        }
    }

    fn format(&self, v: f64) -> String {
        let zero = v.abs() <= self.zero_eps; // also avoids "-0.0"
        match self.exponent {
            None if zero => format!("{:.*}", self.decimals, 0.0),
            None => format!("{:.*}", self.decimals, v),
            Some(_) if zero => "0".to_owned(),
            Some(e) => format!("{:.*}e{e}", self.decimals, v / 10f64.powi(e)),
        }
    }
}

/// Vertical correction (pixels) for legend sample lines on the bitmap backend.
///
/// plotters 0.3.7's `ab_glyph` text path puts the baseline `size / 2` below
/// the top of a layout box it reports as `size / 1.24` high, so vertically
/// centred text sits higher than the point plotters hands the legend closure.
/// Moving the sample line up to the middle of the lowercase letters lines them
/// up again. (SVG text is placed by the viewer and needs no correction.)
fn bitmap_legend_dy(font_px: f64) -> i32 {
    // DejaVu Sans: x-height 1120 units; ab_glyph scales ascent - descent
    // (1901 + 483 units) to `font_px`.
    const X_HEIGHT_RATIO: f64 = 1120.0 / 2384.0;
    let box_h = (font_px / 1.24) as i32;
    let baseline = font_px / 2.0 - f64::from(box_h / 2);
    (baseline - X_HEIGHT_RATIO * font_px / 2.0).round() as i32
}

/// Registers the embedded font once per process; false if it failed to parse.
pub(crate) fn ensure_font_registered() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok())
}

fn render_error<E: std::error::Error + Send + Sync>(
    path: &Path,
    err: DrawingAreaErrorKind<E>,
) -> FigureError {
    FigureError::Render {
        path: path.to_owned(),
        message: err.to_string(),
    }
}

fn encode_png(rgb: &[u8], (width, height): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::with_capacity(256 * 1024);
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

/// `stem` + "." + `ext`, without replacing an extension `stem` may already have.
fn append_extension(stem: &Path, ext: &str) -> PathBuf {
    let mut s: OsString = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Writes through [`super::output::write_atomically`], mapping its error.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FigureError> {
    super::output::write_atomically(path, bytes).map_err(|e| FigureError::Io {
        path: e.path,
        source: e.source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use std::sync::atomic::{AtomicU64, Ordering};

    fn scratch_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "boomdyn-figure-{}-{}-{}",
            name,
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }
    static COUNTER: AtomicU64 = AtomicU64::new(0);

    fn sample_data() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..=500).map(|i| i as f64 * 0.01).collect();
        let flexible = t.iter().map(|&t| (2.0 * t).sin()).collect();
        let rigid = t
            .iter()
            .map(|&t| (-0.6 * t).exp() * (3.0 * t).cos())
            .collect();
        (t, flexible, rigid)
    }

    fn sample_figure<'a>(t: &'a [f64], a: &'a [f64], b: &'a [f64]) -> Figure<'a> {
        Figure {
            title: "Joint angle response",
            x_label: "t [s]",
            y_label: "θ₂ [rad]",
            series: vec![
                Series {
                    label: "flexible",
                    x: t,
                    y: a,
                    style: LineStyle::solid(0),
                },
                Series {
                    label: "rigid",
                    x: t,
                    y: b,
                    style: LineStyle::dashed(1),
                },
            ],
            zoom: Some((0.0, 1.0, "the first second, magnified")),
        }
    }

    #[test]
    fn writes_png_and_svg() {
        let (t, a, b) = sample_data();
        let dir = scratch_dir("ok");
        let stem = dir.join("theta2");
        sample_figure(&t, &a, &b).write_png_and_svg(&stem).unwrap();

        let png = fs::read(dir.join("theta2.png")).unwrap();
        assert!(png.len() > 10_000, "PNG only {} bytes", png.len());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = fs::read_to_string(dir.join("theta2.svg")).unwrap();
        assert!(svg.contains("<svg"));
        assert!(svg.contains("Joint angle response"));
        assert!(svg.contains("θ₂ [rad]"));
        assert!(
            svg.contains("the first second, magnified"),
            "zoom panel drawn"
        );
        // PNG height (big-endian u32 at byte 20 of the IHDR chunk) includes the zoom panel.
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!(height, HEIGHT_WITH_ZOOM);
        // only the two final files, no temporaries left behind
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 2);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn all_nan_is_an_error_and_writes_nothing() {
        let t = [0.0, 1.0, 2.0];
        let nan = [f64::NAN; 3];
        let dir = scratch_dir("nan");
        let stem = dir.join("bad");
        let fig = Figure {
            title: "nothing",
            x_label: "t [s]",
            y_label: "y",
            series: vec![Series {
                label: "nan",
                x: &t,
                y: &nan,
                style: LineStyle::solid(0),
            }],
            zoom: None,
        };
        let err = fig.write_png_and_svg(&stem).unwrap_err();
        assert!(matches!(err, FigureError::NoFiniteData { .. }), "{err}");
        assert!(err.to_string().contains(&*stem.to_string_lossy()), "{err}");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);

        let empty = Figure {
            series: vec![],
            ..fig
        };
        assert!(matches!(
            empty.write_png_and_svg(&stem),
            Err(FigureError::NoFiniteData { .. })
        ));
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn length_mismatch_is_an_error() {
        let dir = scratch_dir("len");
        let fig = Figure {
            title: "t",
            x_label: "x",
            y_label: "y",
            series: vec![Series {
                label: "s",
                x: &[0.0, 1.0],
                y: &[0.0],
                style: LineStyle::default(),
            }],
            zoom: None,
        };
        let err = fig.write_png_and_svg(&dir.join("m")).unwrap_err();
        assert!(matches!(err, FigureError::LengthMismatch { .. }), "{err}");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn small_constant_and_gappy_data_render() {
        let dir = scratch_dir("edge");
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let small = [1e-4, 2e-4, f64::NAN, 1.5e-4, 3e-4];
        let constant = [2.5e-4; 5];
        let fig = Figure {
            title: "edge cases",
            x_label: "x [m]",
            y_label: "y [m]",
            series: vec![
                Series {
                    label: "small",
                    x: &x,
                    y: &small,
                    style: LineStyle::solid(2),
                },
                Series {
                    label: "constant",
                    x: &x,
                    y: &constant,
                    style: LineStyle::dashed(3),
                },
            ],
            zoom: None,
        };
        fig.write_png_and_svg(&dir.join("edge")).unwrap();
        let svg = fs::read_to_string(dir.join("edge.svg")).unwrap();
        assert!(svg.contains("e-4"), "expected scientific tick labels");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tick_format() {
        let f = TickFormat::new((0.0, 5.0), 12);
        assert_eq!(f.exponent, None);
        assert_eq!(f.format(1.5), "1.5");
        assert_eq!(f.format(2.0), "2.0");
        assert_eq!(f.format(-1e-17), "0.0");
        let f = TickFormat::new((-2e-4, 3e-4), 10); // step 1e-4
        assert_eq!(f.format(-2e-4), "-2e-4");
        let f = TickFormat::new((-2e-4, 2.5e-4), 10); // step 0.5e-4
        assert_eq!(f.exponent, Some(-4));
        assert_eq!(f.format(1e-4), "1.0e-4");
        assert_eq!(f.format(-1.5e-4), "-1.5e-4");
        assert_eq!(f.format(5e-5), "0.5e-4");
        assert_eq!(f.format(1e-22), "0");
        let f = TickFormat::new((0.0, 3e6), 10);
        assert_eq!(f.exponent, Some(6));
        assert_eq!(f.format(2.5e6), "2.5e6");
        let f = TickFormat::new((0.0, 1000.0), 10);
        assert_eq!(f.format(200.0), "200");
        let f = TickFormat::new((0.95, 1.05), 10);
        assert_eq!(f.format(1.01), "1.01");
    }
}
