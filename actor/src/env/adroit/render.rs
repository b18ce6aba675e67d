//! Frame strips of Adroit episodes, like the paper's Figures 7–8: frames of deterministic
//! episodes rendered offscreen by MuJoCo (`mujoco-rs` `renderer`, an EGL pbuffer; Debian's Mesa
//! does it in software) and laid out side by side in one PNG.
//!
//! * **Frames.** 320×240 RGB ([`FRAME_WIDTH`] × [`FRAME_HEIGHT`]), from gymnasium-robotics'
//!   default camera (a free camera on the model's centre: Door distance 1.5 m, azimuth 90°;
//!   Hammer 2 m, 45°), with the model's `offsamples` (multisampling) and `shadowsize` (shadow
//!   map) set to 0 for the renderer: about 46 ms a frame in software instead of several times
//!   that, and shadows add little at this size.
//! * **Episodes.** Episode `e` resets from the evaluation stream `(seed, e)` of
//!   [`crate::eval::evaluate`], so with the final-evaluation seed the strip shows the first
//!   episodes of a run's final evaluation. `frames` frames per episode at evenly spaced steps
//!   from the reset state (step 0) to the state after the last step (step 200).
//! * **Strip.** One row per episode, one column per frame, separated by [`GAP`] pixels of
//!   [`GAP_COLOUR`]; written as an 8-bit RGB PNG.
//!
//! Rendering needs `libEGL.so.1` and a Mesa EGL driver at run time (Debian: `libegl1
//! libegl-mesa0 libgl1-mesa-dri`, which `scripts/setup_mujoco.sh` installs when run as root);
//! without them [`render_strip`] returns [`EnvError::Render`] naming them.

use std::io::BufWriter;
use std::path::Path;

use mujoco_rs::prelude::MjvCamera;
use mujoco_rs::renderer::MjRenderer;
use rand::rngs::StdRng;

use super::{door, hammer, Adroit, AdroitDomain, Task, MAX_EPISODE_STEPS};
use crate::env::{Env, EnvError};

/// Width of one frame in pixels.
pub const FRAME_WIDTH: usize = 320;
/// Height of one frame in pixels.
pub const FRAME_HEIGHT: usize = 240;
/// Pixels between frames (and between episode rows).
pub const GAP: usize = 4;
/// Colour of the gaps.
pub const GAP_COLOUR: [u8; 3] = [255, 255, 255];
/// Most frames per episode, and most episodes, of one strip.
pub const MAX_FRAMES: usize = 64;

/// A strip of frames: `rows` episodes × `cols` frames, RGB, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Strip {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width × height × 3` bytes.
    pub rgb: Vec<u8>,
    /// The step each column shows (0: the reset state).
    pub steps: Vec<usize>,
    /// Each episode's return.
    pub returns: Vec<f64>,
    /// Each episode's success (the env's flag on more than
    /// [`crate::eval::SUCCESS_STEPS`] steps).
    pub successes: Vec<bool>,
    /// Seconds spent rendering (scene update, drawing, read-back), all frames together.
    pub render_seconds: f64,
}

impl Strip {
    /// Writes the strip as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), EnvError> {
        let err = |e: &dyn std::fmt::Display| EnvError::Render {
            env: "strip",
            msg: format!("{}: {e}", path.display()),
        };
        let file = std::fs::File::create(path).map_err(|e| err(&e))?;
        let mut enc =
            png::Encoder::new(BufWriter::new(file), self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        let mut w = enc.write_header().map_err(|e| err(&e))?;
        w.write_image_data(&self.rgb).map_err(|e| err(&e))?;
        w.finish().map_err(|e| err(&e))
    }
}

/// The steps at which `frames` frames of a `T`-step episode are taken: evenly spaced from 0 to
/// `T` (both included when `frames ≥ 2`; one frame shows the last state).
pub fn frame_steps(frames: usize, t: usize) -> Vec<usize> {
    match frames {
        0 => vec![],
        1 => vec![t],
        n => (0..n).map(|k| (k * t + (n - 1) / 2) / (n - 1)).collect(),
    }
}

/// Renders `episodes` deterministic episodes of the Adroit task `env_id` in `domain`,
/// `frames` frames each, into one strip. `reset(e)` gives the reset stream of episode `e`;
/// `choose(obs, action)` picks each action.
pub fn render_strip(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    frames: usize,
    reset: impl FnMut(usize) -> StdRng,
    choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<Strip, EnvError> {
    if !(1..=MAX_FRAMES).contains(&episodes) || !(1..=MAX_FRAMES).contains(&frames) {
        return Err(EnvError::Render {
            env: "strip",
            msg: format!("episodes and frames must lie in 1..={MAX_FRAMES}"),
        });
    }
    match env_id {
        door::ID => render_task::<door::DoorTask>(domain, episodes, frames, reset, choose),
        hammer::ID => render_task::<hammer::HammerTask>(domain, episodes, frames, reset, choose),
        other => Err(EnvError::Render {
            env: "strip",
            msg: format!("{other} cannot be rendered (only the Adroit tasks can)"),
        }),
    }
}

/// gymnasium-robotics' `DEFAULT_CAMERA_CONFIG` of a task: (distance, azimuth).
fn camera_config(id: &str) -> (f64, f64) {
    if id == door::ID {
        (1.5, 90.0)
    } else {
        (2.0, 45.0)
    }
}

fn render_task<T: Task>(
    domain: &AdroitDomain,
    episodes: usize,
    frames: usize,
    mut reset: impl FnMut(usize) -> StdRng,
    mut choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<Strip, EnvError> {
    let mut env = Adroit::<T>::new(domain)?;
    let render_err = |e: &dyn std::fmt::Display| EnvError::Render {
        env: T::ID,
        msg: e.to_string().replace(['\n', '\r'], " "),
    };
    // The renderer's copy of the model: no multisampling, no shadow map.
    let mut vis_model = env.model().clone();
    vis_model.vis_mut().quality.offsamples = 0;
    vis_model.vis_mut().quality.shadowsize = 0;
    let mut camera = MjvCamera::new_free(&vis_model);
    (camera.distance, camera.azimuth) = camera_config(T::ID);
    let mut renderer = MjRenderer::builder()
        .width(FRAME_WIDTH as u32)
        .height(FRAME_HEIGHT as u32)
        .num_visual_internal_geom(0)
        .camera(camera)
        .build(&vis_model)
        .map_err(|e| render_err(&format!("offscreen rendering (EGL) failed: {e}; it needs libEGL and Mesa's EGL driver (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri; scripts/setup_mujoco.sh installs them as root)")))?;
    let steps = frame_steps(frames, MAX_EPISODE_STEPS);
    let (cols, rows) = (frames, episodes);
    let width = cols * FRAME_WIDTH + (cols - 1) * GAP;
    let height = rows * FRAME_HEIGHT + (rows - 1) * GAP;
    let mut rgb: Vec<u8> = GAP_COLOUR
        .iter()
        .copied()
        .cycle()
        .take(width * height * 3)
        .collect();
    let spec = env.spec().clone();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut action = vec![0.0f32; spec.action_space.dim()];
    let (mut returns, mut successes) = (vec![], vec![]);
    let mut render_seconds = 0.0;
    for e in 0..rows {
        env.reset(&mut reset(e), &mut obs);
        let (mut ret, mut ok_steps, mut col) = (0.0, 0usize, 0usize);
        for t in 0..=MAX_EPISODE_STEPS {
            while col < cols && steps[col] == t {
                let t0 = std::time::Instant::now();
                renderer
                    .sync_data(&mut env.data)
                    .map_err(|e| render_err(&e))?;
                renderer.render().map_err(|e| render_err(&e))?;
                let frame = renderer
                    .rgb_flat()
                    .ok_or_else(|| render_err(&"no RGB image"))?;
                render_seconds += t0.elapsed().as_secs_f64();
                blit(&mut rgb, width, frame, col, e);
                col += 1;
            }
            if t == MAX_EPISODE_STEPS {
                break;
            }
            choose(&obs, &mut action);
            ret += env.step(&action, &mut obs)?.reward;
            ok_steps += usize::from(env.info_success() == Some(true));
        }
        returns.push(ret);
        successes.push(ok_steps > crate::eval::SUCCESS_STEPS);
    }
    Ok(Strip {
        width,
        height,
        rgb,
        steps,
        returns,
        successes,
        render_seconds,
    })
}

/// Copies one `FRAME_WIDTH × FRAME_HEIGHT` frame into cell (`col`, `row`) of the strip.
fn blit(strip: &mut [u8], width: usize, frame: &[u8], col: usize, row: usize) {
    let (x0, y0) = (col * (FRAME_WIDTH + GAP), row * (FRAME_HEIGHT + GAP));
    for y in 0..FRAME_HEIGHT {
        let src = &frame[y * FRAME_WIDTH * 3..(y + 1) * FRAME_WIDTH * 3];
        let at = ((y0 + y) * width + x0) * 3;
        strip[at..at + FRAME_WIDTH * 3].copy_from_slice(src);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_steps_span_the_episode() {
        assert_eq!(frame_steps(1, 200), [200]);
        assert_eq!(frame_steps(2, 200), [0, 200]);
        assert_eq!(frame_steps(5, 200), [0, 50, 100, 150, 200]);
        let s = frame_steps(8, 200);
        assert_eq!((s[0], s[7], s.len()), (0, 200, 8));
        assert!(s.windows(2).all(|w| w[0] < w[1]), "{s:?}");
    }

    #[test]
    fn blit_places_frames_in_their_cells() {
        let width = 2 * FRAME_WIDTH + GAP;
        let mut strip = vec![0u8; width * FRAME_HEIGHT * 3];
        let frame = vec![7u8; FRAME_WIDTH * FRAME_HEIGHT * 3];
        blit(&mut strip, width, &frame, 1, 0);
        let px = |x: usize, y: usize| strip[(y * width + x) * 3];
        assert_eq!(px(0, 0), 0);
        assert_eq!(px(FRAME_WIDTH + GAP, 0), 7);
        assert_eq!(px(width - 1, FRAME_HEIGHT - 1), 7);
        assert_eq!(px(FRAME_WIDTH + GAP - 1, 10), 0);
    }
}
