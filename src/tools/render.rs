//! `eamarl render`: evaluation episodes drawn as an animated GIF and/or PNG frames: the world's
//! bodies coloured by kind and team (MPE's colours), scenario overlays (UAV-MBS's PoIs, green
//! when covered, and each UAV's coverage radius), motion trails and a step counter. One drawing
//! serves trained policies and the `random` / `still` baselines.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::config::Resolved;
use crate::env::Env;
use crate::env::scenario::Overlay;
use crate::tools::eval::{Episodes, EvalReport, Policy, rollout};

/// One body as drawn.
#[derive(Clone, Debug, PartialEq)]
struct Body {
    pos: [f64; 2],
    size: f64,
    colour: RGBColor,
    /// Opacity of the fill (forests are see-through).
    alpha: f64,
    /// The agent index, for trails.
    agent: Option<usize>,
}

/// One state of an episode.
#[derive(Clone, Debug)]
struct Snapshot {
    episode: usize,
    t: usize,
    bodies: Vec<Body>,
    overlay: Overlay,
}

/// A team's agents in the scenario's colour (the registry's: MPE's red predators, green prey,
/// blue cooperative agents).
fn agent_colour(scenario: &str, team: &str) -> RGBColor {
    let [r, g, b] = crate::config::ScenarioKind::from_name(scenario)
        .map_or([89, 89, 217], |k| k.team_colour(team));
    RGBColor(r, g, b)
}

fn snapshot(env: &Env, episode: usize) -> Snapshot {
    let spec = env.spec();
    let world = &env.world;
    let n = world.n_agents();
    let mut bodies = vec![];
    // forests first (under everything), then the other landmarks, then agents
    let mut landmarks: Vec<Body> = world
        .landmarks()
        .iter()
        .enumerate()
        .map(|(l, e)| {
            let ([r, g, b], alpha) = env.scenario().landmark_colour(world, l);
            let colour = RGBColor(r, g, b);
            Body {
                pos: e.pos,
                size: e.size,
                colour,
                alpha,
                agent: None,
            }
        })
        .collect();
    landmarks.sort_by(|a, b| a.alpha.total_cmp(&b.alpha));
    bodies.extend(landmarks);
    for (i, e) in world.agent_bodies().iter().enumerate().take(n) {
        let team = spec
            .teams
            .iter()
            .find(|(_, m)| m.contains(&i))
            .map_or("agents", |(t, _)| t.as_str());
        bodies.push(Body {
            pos: e.pos,
            size: e.size,
            colour: agent_colour(&spec.scenario, team),
            alpha: 1.0,
            agent: Some(i),
        });
    }
    Snapshot {
        episode,
        t: env.t(),
        bodies,
        overlay: env.scenario().overlay(),
    }
}

/// Options of a rendering.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub episodes: Episodes,
    /// The animated GIF.
    pub gif: Option<PathBuf>,
    /// A folder for PNG frames (`frame_EEE_TTT.png`).
    pub frames: Option<PathBuf>,
    /// Side of the square image in pixels.
    pub size: u32,
    /// GIF frame delay.
    pub delay_ms: u32,
}

/// What was drawn.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub frames: usize,
    pub report: EvalReport,
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: format!("cannot draw: {e}"),
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draw one state; `trail` holds the agents' positions of the previous steps, oldest first.
fn draw_frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Snapshot,
    trail: &[Vec<[f64; 2]>],
    half: f64,
    header: &str,
) -> DrawResult<DB> {
    area.fill(&RGBColor(250, 250, 250))?;
    let (w, h) = area.dim_in_pixel();
    let scale = w.min(h) as f64 / (2.0 * half);
    let px = |p: [f64; 2]| -> (i32, i32) {
        (
            ((p[0] + half) * scale) as i32,
            ((half - p[1]) * scale) as i32,
        )
    };
    let r = |size: f64| ((size * scale).round() as i32).max(2);
    // the arena's centre lines, faint
    area.draw(&PathElement::new(
        vec![px([-half, 0.0]), px([half, 0.0])],
        BLACK.mix(0.06),
    ))?;
    area.draw(&PathElement::new(
        vec![px([0.0, -half]), px([0.0, half])],
        BLACK.mix(0.06),
    ))?;
    for b in s.bodies.iter().filter(|b| b.agent.is_none()) {
        area.draw(&Circle::new(
            px(b.pos),
            r(b.size),
            b.colour.mix(b.alpha).filled(),
        ))?;
    }
    for &(p, covered) in &s.overlay.points {
        let c = if covered {
            RGBColor(30, 160, 60)
        } else {
            RGBColor(200, 60, 60)
        };
        area.draw(&Circle::new(px(p), 3, c.filled()))?;
    }
    if let Some(rc) = s.overlay.agent_radius {
        for b in s.bodies.iter().filter(|b| b.agent.is_some()) {
            area.draw(&Circle::new(px(b.pos), r(rc), b.colour.mix(0.10).filled()))?;
            area.draw(&Circle::new(px(b.pos), r(rc), b.colour.mix(0.5)))?;
        }
    }
    for b in s.bodies.iter().filter(|b| b.agent.is_some()) {
        let i = b.agent.expect("filtered to agents");
        if let Some(tr) = trail.get(i) {
            let pts: Vec<(i32, i32)> = tr
                .iter()
                .chain(std::iter::once(&b.pos))
                .map(|&p| px(p))
                .collect();
            if pts.len() > 1 {
                area.draw(&PathElement::new(pts, b.colour.mix(0.45).stroke_width(2)))?;
            }
        }
    }
    // agents see-through, so a landmark an agent sits on still shows
    for b in s.bodies.iter().filter(|b| b.agent.is_some()) {
        area.draw(&Circle::new(
            px(b.pos),
            r(b.size),
            b.colour.mix(0.7).filled(),
        ))?;
        area.draw(&Circle::new(px(b.pos), r(b.size), BLACK.mix(0.6)))?;
    }
    let covered = if s.overlay.points.is_empty() {
        String::new()
    } else {
        format!(
            "  covered {}/{}",
            s.overlay.points.iter().filter(|p| p.1).count(),
            s.overlay.points.len()
        )
    };
    area.draw(&Text::new(
        format!("{header}  episode {}  step {}{covered}", s.episode + 1, s.t),
        (8, 6),
        ("sans-serif", 15).into_font().color(&BLACK),
    ))?;
    Ok(())
}

/// Half the side of a view that shows every body (and overlay point) of `s`, with a margin.
fn view_half(s: &Snapshot) -> f64 {
    let m = s
        .bodies
        .iter()
        .filter(|b| b.size < 0.5) // a huge forest does not zoom the view out
        .map(|b| {
            let reach = match (b.agent, s.overlay.agent_radius) {
                (Some(_), Some(r)) => r.max(b.size),
                _ => b.size,
            };
            b.pos[0].abs().max(b.pos[1].abs()) + reach
        })
        .chain(
            s.overlay
                .points
                .iter()
                .map(|p| p.0[0].abs().max(p.0[1].abs())),
        )
        .fold(0.0, f64::max);
    m * 1.08
}

/// `env`'s current state drawn as `eamarl render` draws it (no trails, the view fitted to this
/// state, at least [-1, 1]²): `size × size` pixels, rows top to bottom, 3 bytes (RGB) each. The
/// `rgb_array` frame of the Python package's environments.
pub fn rgb_frame(env: &Env, size: u32) -> Result<Vec<u8>, String> {
    crate::tools::plot::register_font();
    let s = snapshot(env, 0);
    let header = env.spec().scenario.clone();
    let mut buf = vec![0u8; size as usize * size as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (size, size)).into_drawing_area();
        draw_frame(&root, &s, &[], view_half(&s).max(1.0), &header).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(buf)
}

/// Play `o.episodes` evaluation episodes of `cfg` (the run in `run_dir` for a trained policy)
/// and draw every state. Files are written under temporary names and renamed.
pub fn render(
    run: &Resolved,
    run_dir: Option<&Path>,
    o: &RenderOptions,
) -> Result<Rendered, Error> {
    crate::tools::plot::register_font();
    let mut snaps: Vec<Snapshot> = vec![];
    let mut scenario = String::new();
    let report = rollout(run, run_dir, &o.episodes, &mut |env, ep| {
        if scenario.is_empty() {
            scenario = env.spec().scenario.clone();
        }
        let world = env.particles().ok_or_else(|| {
            Error::Usage(format!(
                "{}: render draws eamarl's particle worlds; a Python env draws itself (render_mode)",
                env.spec().scenario
            ))
        })?;
        snaps.push(snapshot(world, ep));
        Ok(())
    })?;
    // one view per episode, fitting all of its states
    let mut half = vec![1.0f64; o.episodes.episodes];
    for s in &snaps {
        half[s.episode] = half[s.episode].max(view_half(s));
    }
    let header = match o.episodes.policy {
        Policy::Trained => format!("{scenario}  {}", run.cfg.name),
        p => format!("{scenario}  {} policy", format!("{p:?}").to_lowercase()),
    };
    const TRAIL: usize = 8;
    let trails = |k: usize| -> Vec<Vec<[f64; 2]>> {
        let s = &snaps[k];
        let first = (0..=k)
            .rev()
            .take_while(|&j| snaps[j].episode == s.episode)
            .last()
            .unwrap_or(k);
        let from = k.saturating_sub(TRAIL).max(first);
        let n = s.bodies.iter().filter(|b| b.agent.is_some()).count();
        (0..n)
            .map(|i| {
                snaps[from..k]
                    .iter()
                    .filter_map(|p| p.bodies.iter().find(|b| b.agent == Some(i)).map(|b| b.pos))
                    .collect()
            })
            .collect()
    };
    let size = (o.size, o.size);
    if let Some(gif) = &o.gif {
        let tmp = gif.with_file_name(format!(
            ".{}.tmp",
            gif.file_name()
                .map(|f| f.to_string_lossy())
                .unwrap_or_default()
        ));
        {
            let root = BitMapBackend::gif(&tmp, size, o.delay_ms)
                .map_err(|e| draw_err(gif, e))?
                .into_drawing_area();
            for (k, s) in snaps.iter().enumerate() {
                draw_frame(&root, s, &trails(k), half[s.episode], &header)
                    .map_err(|e| draw_err(gif, e))?;
                root.present().map_err(|e| draw_err(gif, e))?;
            }
        }
        std::fs::rename(&tmp, gif).map_err(|e| Error::Io {
            path: gif.display().to_string(),
            message: e.to_string(),
        })?;
    }
    if let Some(dir) = &o.frames {
        for (k, s) in snaps.iter().enumerate() {
            let path = dir.join(format!("frame_{:03}_{:03}.png", s.episode + 1, s.t));
            let root = BitMapBackend::new(&path, size).into_drawing_area();
            draw_frame(&root, s, &trails(k), half[s.episode], &header)
                .map_err(|e| draw_err(&path, e))?;
            root.present().map_err(|e| draw_err(&path, e))?;
        }
    }
    Ok(Rendered {
        frames: snaps.len(),
        report,
    })
}
