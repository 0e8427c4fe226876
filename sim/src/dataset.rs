//! Rendered training data for a learned segmenter (`proact dataset`; issue
//! 18): randomised tabletop frames with their object instances.
//!
//! Frame `k` of seed `S` depends on `(S, k)` only. Each frame is a scene the
//! scenario generator draws ([`crate::generate`]: 2–10 objects of every kind
//! anywhere on the usable table, against basket walls and each other, in
//! baskets, one possibly in the hand) seen from a camera jittered around the
//! default one, with:
//! - the arm in the ready pose, or its hand anywhere above the table (IK to
//!   a random top-down pose), so that the arm and the hand occlude objects
//!   as they do during picks — a held object moves with the hand;
//! - with [`Options::paint_containers`], containers of any colour (their
//!   scenario's, light greys and whites, anything);
//! - with [`Options::fill_containers`], containers filled as they are
//!   mid-sorting: up to three more objects of any kind each, where they
//!   fit (the generator's initial scenes have few objects in baskets, and a
//!   white ball in a white basket half behind its wall was rare);
//! - lighting and colour jitter applied to the image (gain, per-channel
//!   gain, offset, pixel noise), and seeded depth noise;
//! - every object visible in at least [`MIN_LABEL_PX`] pixels labelled with
//!   its kind (the class index is the kind's place in
//!   [`proact_model::objects::kinds`]), its mask exactly as the renderer
//!   drew it and a polygon around its largest connected part.
//!
//! Objects smaller on screen than [`MIN_LABEL_PX`] are left unlabelled:
//! a few pixels of a ball behind a wall are not something a detector should
//! be asked to find (nor the tracker to trust).

use nalgebra::Point3;

use proact_model::camera::Camera;
use proact_model::objects;
use proact_model::{arm, ik, reach};

use crate::generate;
use crate::render::{Frame, Instance, Renderer};
use crate::scenario::ScenarioError;
use crate::world::World;

/// Objects showing fewer pixels than this are not labelled.
pub const MIN_LABEL_PX: usize = 20;

/// The classes, by index: every object kind's label.
pub fn classes() -> Vec<&'static str> {
    objects::object_labels()
}

/// One labelled object of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// The simulator's uid (stable within the frame only).
    pub uid: u32,
    /// Index into [`classes`].
    pub class: usize,
    pub label: &'static str,
    /// Row-major pixel indices the object shows, ascending.
    pub pixels: Vec<u32>,
    /// Inclusive pixel box `[u0, v0, u1, v1]`.
    pub bbox: [u32; 4],
    /// The outline of its largest 8-connected part, pixel coordinates, in
    /// order around it (at least 3 points).
    pub polygon: Vec<[u32; 2]>,
}

/// One rendered, labelled frame.
#[derive(Debug, Clone)]
pub struct Sample {
    pub frame: Frame,
    pub camera: Camera,
    /// The scenario the scene came from (its generator name).
    pub scene: String,
    pub objects: Vec<Labelled>,
}

/// How [`sample_with`] draws a frame beyond its seed and index.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Options {
    /// Containers painted in any colour (`container_colour`) rather
    /// than their scenario's red and white (`proact dataset
    /// --paint-containers`). Off for the shipped model's data: see
    /// docs/perception.md for what a model trained with it did.
    pub paint_containers: bool,
    /// Up to three more objects of any kind in each container, where they
    /// fit, as a person adding them would put them (`proact dataset
    /// --fill-containers`).
    pub fill_containers: bool,
}

/// Frame `index` of `seed`, as the shipped model's data was drawn. An error
/// is the scenario generator's.
pub fn sample(seed: u64, index: u32) -> Result<Sample, ScenarioError> {
    sample_with(seed, index, Options::default())
}

/// Frame `index` of `seed` drawn with `options`; the rest of the frame is
/// the same whatever the options.
pub fn sample_with(seed: u64, index: u32, options: Options) -> Result<Sample, ScenarioError> {
    let mix = seed
        .wrapping_mul(0xA076_1D64_78BD_642F)
        .wrapping_add(u64::from(index).wrapping_mul(0xE703_7ED1_A0B4_28DB))
        ^ 0x5EED_DA7A_5E70_0000;
    let mut rng = fastrand::Rng::with_seed(mix);
    // The scene: a generated scenario's initial table, from a stream of its
    // own (the sweeps' seeds draw other scenes).
    let scene_seed = seed.wrapping_add(0xDA7A_5E70);
    let mut generated = generate::generate(scene_seed, index)?;
    // Containers of any colour, from a stream of their own (the rest of
    // the frame is drawn as without).
    if options.paint_containers {
        let mut paint = fastrand::Rng::with_seed(mix ^ 0xC010_0125_0000_0000);
        for c in &mut generated.scenario.containers {
            c.color = container_colour(&mut paint, c.color);
        }
    }
    let mut world = World::new(&generated.scenario, 30.0);
    if options.fill_containers {
        let mut fill = fastrand::Rng::with_seed(mix ^ 0xF111_C0F7_0000_0000);
        for i in 0..world.containers.len() {
            for _ in 0..fill.usize(0..=3) {
                let kinds = objects::kinds();
                let kind = kinds[fill.usize(..kinds.len())];
                let yaw = lerp(&mut fill, -std::f64::consts::PI, std::f64::consts::PI);
                world.add_if_room(i, kind, yaw);
            }
        }
    }
    // The arm: ready, or the hand above the table, pointing down.
    if rng.f64() < 0.6 {
        let x = lerp(&mut rng, 0.25, 0.75);
        let y = lerp(&mut rng, -0.45, 0.45);
        let z = lerp(&mut rng, 0.06, 0.42);
        let yaw = lerp(&mut rng, -std::f64::consts::PI, std::f64::consts::PI);
        if let Ok(q) = ik::solve(&reach::top_down(x, y, z, yaw), &arm::ready()) {
            world.set_joints(q);
        }
    }
    let base = Camera::default_tabletop();
    let eye = Point3::new(
        1.20 + lerp(&mut rng, -0.06, 0.06),
        lerp(&mut rng, -0.06, 0.06),
        0.95 + lerp(&mut rng, -0.06, 0.06),
    );
    let target = Point3::new(
        0.45 + lerp(&mut rng, -0.05, 0.05),
        lerp(&mut rng, -0.05, 0.05),
        lerp(&mut rng, -0.02, 0.02),
    );
    let mut camera = Camera::d435_looking_at(eye, target);
    let focal = lerp(&mut rng, 0.96, 1.04);
    camera.fx = base.fx * focal;
    camera.fy = base.fy * focal;
    let mut renderer = Renderer::new(camera, lerp(&mut rng, 0.0, 0.002), rng.u64(..));
    let mut frame = Frame::new(camera.width, camera.height);
    renderer.render(&world, &mut frame);
    jitter(&mut rng, &mut frame.rgb);
    let objects = label(&world, &frame);
    Ok(Sample {
        frame,
        camera,
        scene: generated.name,
        objects,
    })
}

/// A container's colour in a painted frame: its scenario's (red or white)
/// 40 % of the time, a light neutral grey or white, slightly tinted, 30 %
/// (where light objects — a baseball, a lemon-yellow banana — have the
/// least contrast), any colour 30 %. A network trained on two basket
/// colours only learns what a baseball looks like against those two: the
/// shipped model finds a baseball in a red basket at 0.98 and never in a
/// grey or white one (S4).
fn container_colour(rng: &mut fastrand::Rng, own: [u8; 3]) -> [u8; 3] {
    let r = rng.f64();
    if r < 0.4 {
        own
    } else if r < 0.7 {
        let level = lerp(rng, 150.0, 250.0);
        let mut tint = || (level + lerp(rng, -10.0, 10.0)).round().clamp(0.0, 255.0) as u8;
        [tint(), tint(), tint()]
    } else {
        [rng.u8(..), rng.u8(..), rng.u8(..)]
    }
}

fn lerp(rng: &mut fastrand::Rng, a: f64, b: f64) -> f64 {
    a + (b - a) * rng.f64()
}

/// Lighting and colour: a gain, a gain per channel, an offset and pixel
/// noise (the sum of four uniforms, about Gaussian).
fn jitter(rng: &mut fastrand::Rng, rgb: &mut [u8]) {
    let gain = lerp(rng, 0.7, 1.3);
    let channel = [
        lerp(rng, 0.9, 1.1),
        lerp(rng, 0.9, 1.1),
        lerp(rng, 0.9, 1.1),
    ];
    let offset = lerp(rng, -15.0, 15.0);
    let noise = lerp(rng, 0.0, 4.0);
    for (i, p) in rgb.iter_mut().enumerate() {
        let n = if noise > 0.0 {
            (rng.f64() + rng.f64() + rng.f64() + rng.f64() - 2.0) * noise * 1.7
        } else {
            0.0
        };
        let v = f64::from(*p) * gain * channel[i % 3] + offset + n;
        *p = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Every object of `frame` showing at least [`MIN_LABEL_PX`] pixels.
fn label(world: &World, frame: &Frame) -> Vec<Labelled> {
    let (w, h) = (frame.width, frame.height);
    let mut by_uid: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    for (i, &v) in frame.instance.iter().enumerate() {
        if let Instance::Object(uid) = Instance::decode(v) {
            by_uid.entry(uid).or_default().push(i as u32);
        }
    }
    by_uid
        .into_iter()
        .filter(|(_, px)| px.len() >= MIN_LABEL_PX)
        .filter_map(|(uid, pixels)| {
            let kind = world.object(uid)?.kind;
            let class = objects::kinds()
                .iter()
                .position(|k| k.label == kind.label)?;
            let polygon = outline(&pixels, w, h);
            if polygon.len() < 3 {
                return None;
            }
            let (mut u0, mut v0, mut u1, mut v1) = (u32::MAX, u32::MAX, 0, 0);
            for &p in &pixels {
                let (u, v) = (p % w, p / w);
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
            Some(Labelled {
                uid,
                class,
                label: kind.label,
                pixels,
                bbox: [u0, v0, u1, v1],
                polygon,
            })
        })
        .collect()
}

/// The outline of the largest 8-connected part of `pixels` (row-major
/// indices into a `w` × `h` image): Moore-neighbour boundary tracing, then
/// Douglas–Peucker simplification to within one pixel.
pub fn outline(pixels: &[u32], w: u32, h: u32) -> Vec<[u32; 2]> {
    let (wu, hu) = (w as usize, h as usize);
    let mut inside = vec![false; wu * hu];
    for &p in pixels {
        if let Some(c) = inside.get_mut(p as usize) {
            *c = true;
        }
    }
    // The largest part, by flood fill.
    let mut part = vec![0u32; wu * hu];
    let mut best: Option<(usize, u32, usize)> = None; // (size, id, first pixel)
    let mut id = 0;
    let mut stack = Vec::new();
    for &p in pixels {
        let p = p as usize;
        if p >= inside.len() || part[p] != 0 {
            continue;
        }
        id += 1;
        part[p] = id;
        stack.push(p);
        let mut size = 0;
        while let Some(q) = stack.pop() {
            size += 1;
            let (x, y) = ((q % wu) as i64, (q / wu) as i64);
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let n = ny as usize * wu + nx as usize;
                if inside[n] && part[n] == 0 {
                    part[n] = id;
                    stack.push(n);
                }
            }
        }
        if best.is_none_or(|(s, _, _)| size > s) {
            best = Some((size, id, p));
        }
    }
    let Some((size, id, first)) = best else {
        return Vec::new();
    };
    let at = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && part[y as usize * wu + x as usize] == id
    };
    // The first pixel in row-major order is on the outline, its west
    // neighbour outside.
    let start = ((first % wu) as i64, (first / wu) as i64);
    if size == 1 {
        return vec![[start.0 as u32, start.1 as u32]; 3];
    }
    // Clockwise round the outline; done on leaving the start the way the
    // trace first left it (Jacob's criterion: a start pixel the outline
    // passes twice does not end it early).
    let mut trace = vec![start];
    let (mut cur, mut from) = (start, 4usize); // entered from the west
    let mut first_move = None;
    for _ in 0..4 * size + 8 {
        // The neighbours clockwise, from the one after the last outside one.
        let next = (1..=8).map(|k| (from + k) % 8).find_map(|d| {
            let (dx, dy) = NEIGHBOURS[d];
            at(cur.0 + dx, cur.1 + dy).then_some((d, (cur.0 + dx, cur.1 + dy)))
        });
        let Some((d, n)) = next else { break };
        if cur == start {
            match first_move {
                Some(d0) if d0 == d => break,
                Some(_) => {}
                None => first_move = Some(d),
            }
        }
        trace.push(n);
        // Seen from `n`, the last outside neighbour checked is at
        // direction d + 6 (axis moves) or d + 7 (diagonal ones); searching
        // from d + 6 covers both (the skipped one is outside).
        from = (d + 5) % 8;
        cur = n;
    }
    if trace.len() > 1 && trace.last() == Some(&start) {
        trace.pop();
    }
    let points: Vec<[f64; 2]> = trace.iter().map(|&(x, y)| [x as f64, y as f64]).collect();
    let mut keep = vec![false; points.len()];
    if let Some(last) = points.len().checked_sub(1) {
        simplify(&points, 0, last, 1.0, &mut keep);
    }
    let mut out: Vec<[u32; 2]> = points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| [p[0] as u32, p[1] as u32])
        .collect();
    // A sliver thinner than the tolerance: every third traced point.
    if out.len() < 3 {
        out = points
            .iter()
            .step_by((points.len() / 3).max(1))
            .map(|p| [p[0] as u32, p[1] as u32])
            .collect();
    }
    out
}

/// The 8 neighbours clockwise from east (image y down).
const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Douglas–Peucker on `p[a..=b]`: marks the points kept.
fn simplify(p: &[[f64; 2]], a: usize, b: usize, eps: f64, keep: &mut [bool]) {
    keep[a] = true;
    keep[b] = true;
    if b <= a + 1 {
        return;
    }
    let (ax, ay) = (p[a][0], p[a][1]);
    let (bx, by) = (p[b][0], p[b][1]);
    let (dx, dy) = (bx - ax, by - ay);
    let len = (dx * dx + dy * dy).sqrt();
    let (mut far, mut at) = (-1.0, a);
    for (i, q) in p.iter().enumerate().take(b).skip(a + 1) {
        let d = if len < 1e-9 {
            ((q[0] - ax).powi(2) + (q[1] - ay).powi(2)).sqrt()
        } else {
            ((q[0] - ax) * dy - (q[1] - ay) * dx).abs() / len
        };
        if d > far {
            far = d;
            at = i;
        }
    }
    if far > eps {
        simplify(p, a, at, eps, keep);
        simplify(p, at, b, eps, keep);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `(x, y)` is inside the polygon (even–odd rule, pixel centres).
    fn inside(poly: &[[u32; 2]], x: f64, y: f64) -> bool {
        let mut c = false;
        let n = poly.len();
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + n - 1) % n]);
            let (ax, ay, bx, by) = (
                f64::from(a[0]),
                f64::from(a[1]),
                f64::from(b[0]),
                f64::from(b[1]),
            );
            if (ay > y) != (by > y) && x < (bx - ax) * (y - ay) / (by - ay) + ax {
                c = !c;
            }
        }
        c
    }

    #[test]
    fn the_outline_of_a_disc_follows_it_within_a_pixel_and_ignores_a_speck() {
        let (w, h) = (64u32, 48u32);
        let mut px = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (f64::from(x) - 30.0, f64::from(y) - 20.0);
                if dx * dx + dy * dy <= 12.0 * 12.0 {
                    px.push(y * w + x);
                }
            }
        }
        px.push(45 * w + 60); // a speck apart: not the largest part
        px.sort_unstable();
        let poly = outline(&px, w, h);
        assert!(poly.len() >= 8 && poly.len() < 80, "{} points", poly.len());
        for p in &poly {
            let r = ((f64::from(p[0]) - 30.0).powi(2) + (f64::from(p[1]) - 20.0).powi(2)).sqrt();
            assert!((r - 12.0).abs() <= 1.5, "{p:?} is {r:.2} from the centre");
        }
        // The polygon holds the disc's inside and not its outside.
        assert!(inside(&poly, 30.0, 20.0));
        assert!(inside(&poly, 25.0, 15.0));
        assert!(!inside(&poly, 30.0, 35.0));
        assert!(!inside(&poly, 60.0, 45.0), "the speck is not in it");
    }

    #[test]
    fn an_l_shape_keeps_its_corners() {
        let (w, h) = (20u32, 20u32);
        let mut px = Vec::new();
        for y in 2..12 {
            for x in 2..6 {
                px.push(y * w + x);
            }
        }
        for y in 8..12 {
            for x in 6..14 {
                px.push(y * w + x);
            }
        }
        px.sort_unstable();
        let poly = outline(&px, w, h);
        for corner in [[2, 2], [5, 2], [13, 8], [13, 11], [2, 11]] {
            assert!(poly.contains(&corner), "{corner:?} missing from {poly:?}");
        }
        assert!(inside(&poly, 3.5, 5.0) && inside(&poly, 10.0, 9.5));
        assert!(!inside(&poly, 10.0, 4.0), "the notch is outside");
    }

    #[test]
    fn frames_repeat_per_seed_and_label_what_the_renderer_drew() {
        let a = sample(3, 5).expect("sample");
        let b = sample(3, 5).expect("sample");
        assert_eq!(a.frame.rgb, b.frame.rgb, "deterministic");
        assert_eq!(a.objects, b.objects);
        let c = sample(3, 6).expect("sample");
        assert_ne!(a.frame.rgb, c.frame.rgb, "frames differ");
        let mut arm_posed = 0;
        let mut labelled = 0;
        for k in 0..12 {
            let s = sample(11, k).expect("sample");
            let shows_arm = s.frame.instance.iter().any(|&v| {
                matches!(
                    Instance::decode(v),
                    Instance::ArmLink(_) | Instance::Gripper
                )
            });
            arm_posed += usize::from(shows_arm);
            for o in &s.objects {
                labelled += 1;
                assert!(o.pixels.len() >= MIN_LABEL_PX);
                assert_eq!(classes()[o.class], o.label);
                // Every labelled pixel shows that object in the buffer.
                for &p in &o.pixels {
                    assert_eq!(
                        Instance::decode(s.frame.instance[p as usize]),
                        Instance::Object(o.uid)
                    );
                }
                let [u0, v0, u1, v1] = o.bbox;
                for p in &o.polygon {
                    assert!((u0..=u1).contains(&p[0]) && (v0..=v1).contains(&p[1]));
                }
            }
        }
        assert!(labelled >= 24, "{labelled} objects in 12 frames");
        assert!(arm_posed >= 1, "the arm shows in some frames");
    }

    #[test]
    fn containers_come_in_every_colour_the_scenario_ones_included() {
        let mut rng = fastrand::Rng::with_seed(5);
        let own = [200, 40, 40];
        let (mut kept, mut light, mut other) = (0, 0, 0);
        for _ in 0..1000 {
            let c = container_colour(&mut rng, own);
            let (lo, hi) = (*c.iter().min().unwrap_or(&0), *c.iter().max().unwrap_or(&0));
            if c == own {
                kept += 1;
            } else if lo >= 140 && hi - lo <= 20 {
                light += 1;
            } else {
                other += 1;
            }
        }
        for (what, n, share) in [
            ("kept", kept, 0.4),
            ("light", light, 0.3),
            ("other", other, 0.3),
        ] {
            assert!(
                (f64::from(n) / 1000.0 - share).abs() < 0.06,
                "{what}: {n} of 1000"
            );
        }
        // In the frames: a container's brightest pixel (lit from above,
        // jittered) is far from both scenario colours in some of them.
        let painted = Options {
            paint_containers: true,
            ..Options::default()
        };
        let far = |options: Options| {
            (0..8)
                .filter(|&k| {
                    let s = sample_with(4, k, options).expect("sample");
                    let mut best = [0u8; 3];
                    for (i, &v) in s.frame.instance.iter().enumerate() {
                        if matches!(Instance::decode(v), Instance::Container(_)) {
                            let px = &s.frame.rgb[i * 3..i * 3 + 3];
                            if px.iter().map(|&c| u32::from(c)).sum::<u32>()
                                > best.iter().map(|&c| u32::from(c)).sum::<u32>()
                            {
                                best.copy_from_slice(px);
                            }
                        }
                    }
                    [[200u8, 40, 40], [235, 235, 235]].iter().all(|own| {
                        own.iter()
                            .zip(best)
                            .map(|(&a, b)| (i32::from(a) - i32::from(b)).abs())
                            .max()
                            .unwrap_or(0)
                            > 60
                    })
                })
                .count()
        };
        assert!(far(painted) >= 1, "{} of 8 painted frames", far(painted));
        assert_eq!(far(Options::default()), 0, "unpainted: red and white only");
        let (a, b) = (
            sample_with(4, 2, painted).expect("sample"),
            sample(4, 2).expect("sample"),
        );
        assert_eq!(a.objects.len(), b.objects.len(), "the same scene");
    }

    #[test]
    fn filled_containers_show_more_objects_in_the_same_scenes() {
        let filled = Options {
            fill_containers: true,
            ..Options::default()
        };
        let (mut plain, mut more, mut fuller) = (0, 0, 0);
        for k in 0..8 {
            let a = sample(6, k).expect("sample");
            let b = sample_with(6, k, filled).expect("sample");
            plain += a.objects.len();
            more += b.objects.len();
            // What was there still is, by kind (a filled container may hide
            // a little more of what stands behind it).
            for label in classes() {
                let count = |s: &Sample| s.objects.iter().filter(|o| o.label == label).count();
                assert!(count(&b) + 1 >= count(&a), "frame {k}: fewer {label}s");
            }
            // The new objects show: more labelled object pixels.
            let shown = |s: &Sample| s.objects.iter().map(|o| o.pixels.len()).sum::<usize>();
            fuller += usize::from(shown(&b) > shown(&a));
        }
        assert!(more >= plain + 8, "{more} objects filled against {plain}");
        assert!(fuller >= 5, "{fuller} of 8 frames show more object pixels");
    }
}
