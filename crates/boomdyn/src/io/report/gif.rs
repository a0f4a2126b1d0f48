//! The animation as an animated GIF, for slides and issue trackers: the first panel at the
//! default magnification, in real time at 12.5 frames per second (evenly slower for runs
//! longer than 20 s, at most 250 frames), 640 x 400 pixels. Each frame is drawn with plotters
//! into a pixel buffer, mapped to one fixed palette (the drawing's colours exactly, a colour
//! cube for the rest) and encoded with the `gif` crate, all in memory.

use super::animation::{Animation, Panel, Track};
use crate::io::figure::ensure_font_registered;
use plotters::prelude::*;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 400;
/// Frame delay in the GIF's unit of 10 ms: 12.5 frames per second.
const DELAY: u16 = 8;
const MAX_FRAMES: usize = 250;

const ARM: RGBColor = RGBColor(0x15, 0x65, 0xc0);
const GHOST: RGBColor = RGBColor(0xa8, 0xa8, 0xa8);
const PLATFORM: RGBColor = RGBColor(0x2e, 0x7d, 0x32);
const ROD: RGBColor = RGBColor(0x61, 0x61, 0x61);
const GROUND: RGBColor = RGBColor(0x42, 0x42, 0x42);
const NEUTRAL: [f64; 3] = [189.0, 189.0, 189.0];
const PUSH: [f64; 3] = [198.0, 40.0, 40.0];
const PULL: [f64; 3] = [106.0, 27.0, 154.0];

/// A track's points in metres at one stored frame, deflection magnified `s` times.
fn points(animation: &Animation, track: &Track, frame: usize, s: f64) -> Vec<[f64; 2]> {
    (0..animation.points_per_frame())
        .map(|k| animation.point(track, frame, s, k))
        .collect()
}

/// The drawing's own colours, kept exact in the palette.
const EXACT: [RGBColor; 7] = [WHITE, BLACK, ARM, GHOST, PLATFORM, ROD, GROUND];

/// The GIF's one global palette: the drawing's own colours, then a 6 x 6 x 6 colour cube for
/// the rest (the barrels' shades, the edges of anti-aliased text); 223 entries.
fn palette() -> Vec<u8> {
    let mut out: Vec<u8> = EXACT.iter().flat_map(|c| [c.0, c.1, c.2]).collect();
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                out.extend([r * 51, g * 51, b * 51]);
            }
        }
    }
    out
}

/// The palette index of an RGB pixel: its exact colour, or the nearest cube entry.
fn palette_index(p: &[u8]) -> u8 {
    if let Some(i) = EXACT.iter().position(|c| [c.0, c.1, c.2] == p[..3]) {
        return i as u8;
    }
    let level = |v: u8| (u16::from(v) + 25) / 51;
    (EXACT.len() as u16 + 36 * level(p[0]) + 6 * level(p[1]) + level(p[2])) as u8
}

/// The stored frame nearest to time `t` (s).
fn nearest_frame(times: &[f64], t: f64) -> usize {
    match times.binary_search_by(|v| v.total_cmp(&t)) {
        Ok(i) => i,
        Err(0) => 0,
        Err(i) if i >= times.len() => times.len() - 1,
        Err(i) => {
            if t - times[i - 1] < times[i] - t {
                i - 1
            } else {
                i
            }
        }
    }
}

fn mix(a: [f64; 3], b: [f64; 3], f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    let c = |i: usize| (a[i] + f * (b[i] - a[i])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// What one GIF frame shows: the frame of each track and the deflection factor.
struct Shot {
    frames: Vec<usize>,
    factor: f64,
    t: f64,
}

/// The GIF's frames: real time at 12.5 per second, or evenly spread over a long run.
fn shots(animation: &Animation, panel: &Panel) -> Vec<Shot> {
    let duration = animation.duration.max(0.0);
    let interval = (f64::from(DELAY) / 100.0).max(duration / MAX_FRAMES as f64);
    let count = ((duration / interval).floor() as usize + 1).clamp(2, MAX_FRAMES);
    (0..count)
        .map(|k| {
            let t = (k as f64 * interval).min(duration);
            let factor = match &panel.oscillation {
                Some(o) => {
                    animation.default_scale * (2.0 * std::f64::consts::PI * o.display_hz * t).cos()
                }
                None => animation.default_scale,
            };
            let frames = panel
                .tracks
                .iter()
                .map(|_| nearest_frame(&animation.time, t))
                .collect();
            Shot { frames, factor, t }
        })
        .collect()
}

/// Extent (m) of everything drawn over all frames, padded; x0, x1, y0, y1.
fn extent(animation: &Animation, panel: &Panel) -> [f64; 4] {
    let mut b = [0.0f64, 0.0, 0.0, 0.0];
    let s = animation.default_scale;
    for track in &panel.tracks {
        for frame in 0..track.frames {
            for sign in [-1.0, 1.0] {
                for p in points(animation, track, frame, sign * s) {
                    b = [
                        b[0].min(p[0]),
                        b[1].max(p[0]),
                        b[2].min(p[1]),
                        b[3].max(p[1]),
                    ];
                }
            }
        }
    }
    let pad = 0.08 * (b[1] - b[0]).max(b[3] - b[2]).max(1.0);
    [b[0] - pad, b[1] + pad, b[2] - pad, b[3] + pad]
}

/// Encode the animation's first panel as an animated GIF.
pub(crate) fn encode(animation: &Animation) -> Result<Vec<u8>, String> {
    let panel = animation
        .panels
        .first()
        .ok_or_else(|| "the animation has no panel".to_string())?;
    if panel.tracks.iter().all(|t| t.frames == 0) {
        return Err("the animation has no frames".into());
    }
    if !ensure_font_registered() {
        return Err("the embedded font could not be loaded".into());
    }
    let [x0, x1, y0, y1] = extent(animation, panel);
    let metre = (f64::from(WIDTH) / (x1 - x0)).min(f64::from(HEIGHT - 30) / (y1 - y0));
    let ox = (f64::from(WIDTH) - metre * (x1 - x0)) / 2.0;
    let oy = (f64::from(HEIGHT - 30) - metre * (y1 - y0)) / 2.0;
    let px = |p: [f64; 2]| -> (i32, i32) {
        (
            (ox + metre * (p[0] - x0)).round() as i32,
            (f64::from(HEIGHT - 30) - oy - metre * (p[1] - y0)).round() as i32 + 30,
        )
    };
    let force_max = panel
        .tracks
        .iter()
        .flat_map(|t| t.cylinders.iter().flat_map(|c| c.force_n.iter()))
        .fold(0.0f64, |m, &f| m.max((f as f64).abs()))
        .max(1.0);
    let main = panel.tracks.iter().position(|t| !t.ghost).unwrap_or(0);
    let (nb, ppb, nc) = (
        animation.boom_lengths.len(),
        animation.points_per_boom,
        animation.cylinders,
    );
    let mut out = Vec::new();
    {
        let mut encoder = ::gif::Encoder::new(&mut out, WIDTH as u16, HEIGHT as u16, &palette())
            .map_err(|e| e.to_string())?;
        encoder
            .set_repeat(::gif::Repeat::Infinite)
            .map_err(|e| e.to_string())?;
        let mut rgb = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
        for shot in shots(animation, panel) {
            {
                let root =
                    BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area();
                let fail = |e: DrawingAreaErrorKind<_>| e.to_string();
                root.fill(&WHITE).map_err(fail)?;
                // The platform's path up to now.
                let track = &panel.tracks[main];
                if panel.oscillation.is_none() {
                    let now = shot.frames[main];
                    let path: Vec<(i32, i32)> = (0..=now.min(track.frames.saturating_sub(1)))
                        .map(|f| px(points(animation, track, f, shot.factor)[nb * ppb + 2 * nc]))
                        .collect();
                    root.draw(&PathElement::new(path, PLATFORM.stroke_width(1)))
                        .map_err(fail)?;
                }
                // The ground under the fixed points, and a post up to each.
                let fixed = &animation.fixed_points;
                let y = fixed.iter().map(|p| p[1]).fold(0.0f64, f64::min) - 0.35;
                let x0 = fixed.iter().map(|p| p[0]).fold(0.0f64, f64::min) - 0.8;
                let x1 = fixed.iter().map(|p| p[0]).fold(0.0f64, f64::max) + 0.8;
                root.draw(&PathElement::new(
                    vec![px([x0, y]), px([x1, y])],
                    GROUND.stroke_width(2),
                ))
                .map_err(fail)?;
                for &p in fixed {
                    root.draw(&PathElement::new(
                        vec![px(p), px([p[0], y])],
                        GROUND.stroke_width(3),
                    ))
                    .map_err(fail)?;
                }
                for (t, &frame) in panel.tracks.iter().zip(&shot.frames) {
                    let s = if t.deflection.is_empty() {
                        0.0
                    } else {
                        shot.factor
                    };
                    let p = points(animation, t, frame, s);
                    for j in 0..nc {
                        let (a, b) = (p[nb * ppb + 2 * j], p[nb * ppb + 2 * j + 1]);
                        let m = [a[0] + 0.55 * (b[0] - a[0]), a[1] + 0.55 * (b[1] - a[1])];
                        let barrel = if t.ghost {
                            GHOST
                        } else {
                            let f = t
                                .cylinders
                                .get(j)
                                .and_then(|c| c.force_n.get(frame))
                                .map(|&f| f as f64);
                            match f {
                                Some(f) if f >= 0.0 => mix(NEUTRAL, PUSH, f / force_max),
                                Some(f) => mix(NEUTRAL, PULL, -f / force_max),
                                None => GHOST,
                            }
                        };
                        let rod = if t.ghost { GHOST } else { ROD };
                        root.draw(&PathElement::new(vec![px(a), px(b)], rod.stroke_width(3)))
                            .map_err(fail)?;
                        root.draw(&PathElement::new(
                            vec![px(a), px(m)],
                            barrel.stroke_width(8),
                        ))
                        .map_err(fail)?;
                    }
                    let colour = if t.ghost { GHOST } else { ARM };
                    for k in 0..nb {
                        let line: Vec<(i32, i32)> =
                            p[k * ppb..(k + 1) * ppb].iter().map(|&q| px(q)).collect();
                        root.draw(&PathElement::new(
                            line,
                            colour.stroke_width(if t.ghost { 3 } else { 5 }),
                        ))
                        .map_err(fail)?;
                    }
                    let tip = px(p[nb * ppb + 2 * nc]);
                    let basket = [(tip.0 - 7, tip.1 - 14), (tip.0 + 7, tip.1)];
                    let style = if t.ghost {
                        GHOST.stroke_width(2)
                    } else {
                        PLATFORM.filled()
                    };
                    root.draw(&Rectangle::new(basket, style)).map_err(fail)?;
                }
                let text = match &panel.oscillation {
                    Some(_) => format!("{}, deflection x{}", panel.title, animation.default_scale),
                    None => format!(
                        "t = {:.2} s   deflection x{}   {}",
                        shot.t, animation.default_scale, panel.title
                    ),
                };
                root.draw(&Text::new(text, (10, 8), ("sans-serif", 16).into_font()))
                    .map_err(fail)?;
                root.present().map_err(fail)?;
            }
            let indices: Vec<u8> = rgb.chunks_exact(3).map(palette_index).collect();
            let frame = ::gif::Frame {
                width: WIDTH as u16,
                height: HEIGHT as u16,
                delay: DELAY,
                buffer: std::borrow::Cow::Owned(indices),
                ..::gif::Frame::default()
            };
            encoder.write_frame(&frame).map_err(|e| e.to_string())?;
        }
    }
    Ok(out)
}
