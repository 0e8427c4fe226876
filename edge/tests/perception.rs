//! The state estimator on rendered frames of whole simulated episodes: the
//! arm moves, occludes and carries objects; objects appear and disappear.
//! Identities are checked against the simulator's ground truth, which the
//! estimator never sees.

mod rig;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::perception::mask::Mask;
use proact_edge::perception::pose::{self, Model};
use proact_edge::perception::segment::{
    Detection, ErrorModel, FrameView, SegmentError, Segmenter, SimSegmenter,
};
use proact_model::{arm, objects};
use proact_sim::scenario::Scenario;
use proact_sim::world::{Fired, World};
use rig::{Cmd, Rig, line, pick_place, scenario, watch_still};

#[test]
fn s2_a_whole_episode_keeps_every_identity_and_finds_the_added_cube() {
    let params = EstimatorParams::default();
    let mut rig = Rig::new(&scenario("S2"), params, ErrorModel::default());
    rig.idle(3);
    assert_eq!(rig.est.tracks().len(), 4, "every object found at the start");
    let mut q = rig.world.q;
    let mut step = 0;
    // Sort: each object on the table into its basket, the added cube too.
    for (label, bin) in [
        ("banana", "white_basket"),
        ("tennis_ball", "red_basket"),
        ("mustard_bottle", "white_basket"),
        ("cube", "red_basket"),
    ] {
        let obj = if label == "cube" {
            // The cube on the table (not the one already in the basket).
            rig.world
                .objects
                .iter()
                .filter(|o| o.kind.label == "cube")
                .map(|o| o.pose.translation.vector)
                .find(|p| p.y < 0.25)
                .expect("the added cube")
        } else {
            rig.centre_of(label)
        };
        let (pick, place) = pick_place(&mut q, obj, rig.bin(bin));
        step += 1;
        rig.run(&pick, step);
        assert!(
            rig.est.state(&rig.robot, 0).gripper.holding.is_some(),
            "{label}: held after the pick"
        );
        step += 1;
        rig.run(&place, step);
        rig.idle(5);
    }
    // The cube was added during the first pick.
    let (added_frame, _) = rig
        .fired
        .iter()
        .find(|(_, f)| matches!(f, Fired::Added { .. }))
        .expect("the cube was added");
    let Fired::Added { uid } = rig
        .fired
        .iter()
        .find(|(_, f)| matches!(f, Fired::Added { .. }))
        .expect("added")
        .1
    else {
        unreachable!()
    };
    let track = rig
        .ids
        .iter()
        .find(|(_, u)| **u == uid)
        .map(|(t, _)| *t)
        .expect("the cube got a track");
    assert!(track > 4, "a new ID");
    assert!(
        rig.removed_at.is_empty(),
        "nothing was removed: {:?}",
        rig.removed_at
    );
    assert_eq!(rig.ids.len(), 5, "five objects, five IDs");
    assert!(
        rig.containers_removed_at.is_empty(),
        "the arm over the baskets removes none"
    );
    let _ = added_frame;
    // Final state: everything sorted, as perception sees it.
    let state = rig.est.state(&rig.robot, 0);
    for o in &state.objects {
        let want = if objects::object(&o.label).map(|k| k.category()) == Some("shape") {
            "red_basket"
        } else {
            "white_basket"
        };
        assert_eq!(o.location.as_str(), want, "{} ends in its basket", o.label);
    }
}

#[test]
fn s2_the_added_cube_gets_an_id_within_n_frames_of_appearing() {
    for n in [1u32, 5, 10] {
        let params = EstimatorParams {
            update_every: n,
            ..EstimatorParams::default()
        };
        let mut rig = Rig::new(&scenario("S2"), params, ErrorModel::default());
        let mut q = rig.world.q;
        let (pick, place) = pick_place(&mut q, rig.centre_of("banana"), rig.bin("white_basket"));
        let all: Vec<Cmd> = pick.iter().chain(&place).copied().collect();
        let mut first_tracked = None;
        for (k, c) in all.iter().enumerate() {
            rig.tick(Some(*c), Some((1, (k + 1) as f64 / all.len() as f64)));
            let added = rig.fired.iter().find_map(|(_, e)| match e {
                Fired::Added { uid } => Some(*uid),
                _ => None,
            });
            if let Some(uid) = added
                && first_tracked.is_none()
                && rig.ids.values().any(|&u| u == uid)
            {
                first_tracked = Some((uid, rig.frames - 1));
            }
        }
        let (uid, tracked) = first_tracked.expect("the added cube was tracked");
        // Appearing: the first frame in which enough of it is in view for
        // the CMR test (its minimum area).
        let visible = *rig.first_visible.get(&uid).expect("it came into view");
        assert!(
            tracked >= visible && tracked - visible < u64::from(n),
            "n = {n}: in view at frame {visible}, tracked at {tracked}"
        );
    }
}

#[test]
fn a_held_object_seen_away_from_its_predicted_place_is_no_new_object() {
    // The joint state paired with every other frame is 8 ticks (8 cm of TCP
    // motion) old — a camera and a joint-state stream paired unevenly. The
    // banana is long: lifted out of the basket, the part the camera sees
    // (and its centroid) changes too. Neither may make the banana in the
    // hand a second object (a phantom the planner then avoids).
    let mut rig = Rig::new(
        &scenario("S7"),
        EstimatorParams::default(),
        ErrorModel::default(),
    );
    rig.lag = 8;
    rig.idle(3 + rig.lag);
    assert_eq!(rig.est.tracks().len(), 4);
    let mut q = rig.world.q;
    let (pick, place) = pick_place(&mut q, rig.centre_of("banana"), rig.bin("red_basket"));
    rig.run(&pick, 1);
    rig.run(&place, 2);
    rig.idle(5 + rig.lag);
    // check_identities ran on every frame (no second track for one object);
    // the cube S7 adds during the first action is the one new track.
    let tracks: Vec<(u32, &str)> = rig.est.tracks().iter().map(|t| (t.id, t.label())).collect();
    assert_eq!(tracks.len(), rig.world.objects.len(), "{tracks:?}");
    let state = rig.est.state(&rig.robot, 0);
    let banana = state.objects.iter().find(|o| o.label == "banana");
    assert_eq!(
        banana.map(|o| o.location.as_str().to_owned()),
        Some("red_basket".to_owned())
    );
}

#[test]
fn noisy_detections_create_and_swap_no_ids() {
    let errors = ErrorModel {
        miss_rate: 0.2,
        confusion_rate: 0.1,
        mask_jitter_px: 2,
    };
    let params = EstimatorParams {
        update_every: 3,
        ..EstimatorParams::default()
    };
    let mut rig = Rig::new(&scenario("S1"), params, errors);
    rig.idle(90);
    assert_eq!(rig.ids.len(), 4, "four objects, four IDs: {:?}", rig.ids);
    assert!(rig.removed_at.is_empty(), "misses are not removals");
    let state = rig.est.state(&rig.robot, 0);
    for o in &state.objects {
        let truth = rig.world.object(rig.ids[&o.id]).expect("present");
        assert_eq!(o.label, truth.kind.label, "the majority label wins");
        assert!(o.confidence > 0.5 && o.confidence <= 1.0);
    }
}

#[test]
fn poses_on_rendered_frames_are_within_a_centimetre_and_ten_degrees() {
    let mut worst_p: f64 = 0.0;
    let mut worst_r: f64 = 0.0;
    for name in ["S1", "S2", "S3", "S4", "S6", "S7"] {
        let mut rig = Rig::new(
            &scenario(name),
            EstimatorParams::default(),
            ErrorModel::default(),
        );
        rig.idle(2);
        for t in rig.est.tracks() {
            let truth = rig.world.object(rig.ids[&t.id]).expect("present");
            let model = Model::of(truth.kind);
            let (dp, dr) = pose::pose_error(&model, &t.pose, &truth.pose);
            let adds = pose::add_s(&model, &t.pose, &truth.pose);
            assert!(
                dp <= 0.01,
                "{name} {}: position off by {dp:.4} m",
                truth.kind.label
            );
            assert!(
                adds <= 0.01,
                "{name} {}: ADD-S {adds:.4} m",
                truth.kind.label
            );
            worst_p = worst_p.max(dp);
            if let Some(dr) = dr
                && !truth.kind.symmetric()
            {
                assert!(
                    dr.to_degrees() <= 10.0,
                    "{name} {}: rotation off by {:.1}°",
                    truth.kind.label,
                    dr.to_degrees()
                );
                worst_r = worst_r.max(dr.to_degrees());
            }
        }
    }
    eprintln!(
        "worst position error {:.2} mm, worst rotation error {worst_r:.2}°",
        worst_p * 1e3
    );
}

#[test]
fn an_object_seen_only_past_a_tall_near_wall_is_estimated_where_it_stands() {
    // Generated G1-0009: a cube 1.5 cm inside a 12 cm basket wall on the
    // camera's side shows only a 2 cm strip of the far side of its top
    // (a little more here, where it is first found).
    // Every first guess lies away from the camera, where the camera would
    // see the floor through the cube; the best of them, 4 cm off, stood,
    // and the grasp closed on nothing four times.
    let text = r#"
name = "past the near wall"
goal = { text = "Put the shape items into the white_basket.", assign = { "shape" = "white_basket" } }

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.371, -0.47]
size = [0.233, 0.256, 0.118]

[[object]]
kind = "cube"
at = "white_basket"
"#;
    let s = Scenario::parse(text, std::path::Path::new("near.toml")).expect("valid");
    for (x, y, yaw) in [
        (0.43, -0.534, -81.0_f64),
        (0.435, -0.534, -81.0),
        (0.425, -0.45, 10.0),
        (0.43, -0.40, 45.0),
        (0.42, -0.50, 0.0),
    ] {
        let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
        let cube = &mut rig.world.objects[0];
        let floor = objects::container("basket").map_or(0.008, |k| k.wall);
        cube.pose = Isometry3::from_parts(
            Translation3::new(x, y, floor + cube.kind.size()[2] / 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians()),
        );
        let truth = cube.pose;
        let model = Model::of(cube.kind);
        rig.idle(3);
        let tracks = rig.est.tracks();
        assert_eq!(tracks.len(), 1, "({x}, {y}): the cube is seen");
        let (dp, _) = pose::pose_error(&model, &tracks[0].pose, &truth);
        assert!(
            dp <= 0.01,
            "({x}, {y}): estimated at {:?}, {dp:.3} m off",
            tracks[0].pose.translation.vector
        );
    }
}

#[test]
fn the_augmented_image_numbers_every_object() {
    let mut rig = Rig::new(
        &scenario("S1"),
        EstimatorParams::default(),
        ErrorModel::default(),
    );
    rig.idle(1);
    let img = rig.est.augmented(&rig.frame.rgb);
    assert_eq!(img.len(), rig.frame.rgb.len());
    let cam = *rig.est.camera();
    for t in rig.est.tracks() {
        // Around the projected centre there is the ID box (black + white).
        let c = cam.to_camera(&Point3::from(t.pose.translation.vector));
        let (u, v) = cam.project(&c).expect("in front");
        let mut white = 0;
        for dv in -12i64..=12 {
            for du in -20i64..=20 {
                let (x, y) = (u as i64 + du, v as i64 + dv);
                let i = ((y * i64::from(cam.width) + x) * 3) as usize;
                if img[i..i + 3] == [255, 255, 255] && rig.frame.rgb[i..i + 3] != [255, 255, 255] {
                    white += 1;
                }
            }
        }
        assert!(white > 20, "track {}: number drawn ({white} px)", t.id);
    }
}

/// The sim segmenter, the mug seen only in one edge band of its mask — the
/// left 15 %, then the right 15 %, switching every `every` frames —
/// as when the arm hides the rest of it.
#[derive(Debug)]
struct Pieces {
    inner: SimSegmenter,
    frame: u64,
    every: u64,
}

impl Segmenter for Pieces {
    fn segment(&mut self, frame: &FrameView<'_>) -> Result<Vec<Detection>, SegmentError> {
        let left = (self.frame / self.every).is_multiple_of(2);
        self.frame += 1;
        let mut out = self.inner.segment(frame)?;
        for d in out.iter_mut().filter(|d| d.label == "mug") {
            let w = d.mask.width;
            let cols: Vec<u32> = d.mask.pixels().iter().map(|p| p % w).collect();
            let (lo, hi) = (
                cols.iter().copied().min().unwrap_or(0),
                cols.iter().copied().max().unwrap_or(0),
            );
            let band = (hi - lo) * 3 / 20;
            let keep: Vec<u32> = d
                .mask
                .pixels()
                .iter()
                .copied()
                .filter(|p| {
                    let c = p % w;
                    if left { c <= lo + band } else { c >= hi - band }
                })
                .collect();
            d.mask = Mask::from_indices(w, d.mask.height, keep);
        }
        Ok(out)
    }
}

#[test]
fn a_partly_hidden_object_seen_in_pieces_keeps_its_one_id() {
    // A mug whose visible part jumps from one side to the other (the arm
    // in front of it; in a generated scenario this made a phantom mug
    // that every later pick then avoided): the pieces' masks do not
    // overlap and their centroids lie farther apart than the tracker's
    // gate. Each lies inside the mug's box: it is the mug, never a second
    // one.
    let text = r#"
name = "a mug"
goal = { text = "Put the mug into the red_basket.", assign = { "mug" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.6, -0.367]
size = [0.22, 0.239, 0.091]

[[object]]
kind = "mug"
at = [0.45, 0.1]
yaw_deg = 159

[[object]]
kind = "sugar_box"
at = [0.6, 0.2]
yaw_deg = 93
"#;
    let s = Scenario::parse(text, std::path::Path::new("mug.toml")).expect("valid");
    let world = World::new(&s, 30.0);
    let mug = world
        .objects
        .iter()
        .find(|o| o.kind.label == "mug")
        .map(|o| o.uid);
    assert!(mug.is_some());
    let pieces = Pieces {
        inner: SimSegmenter::new(ErrorModel::default(), 60, 7),
        frame: 0,
        every: 10,
    };
    let est = watch_still(&world, pieces, 60, |k, _, report| {
        assert!(
            k == 0 || report.added.is_empty(),
            "frame {k}: {:?} added",
            report.added
        );
    });
    let mugs = est.tracks().iter().filter(|t| t.label() == "mug").count();
    assert_eq!(mugs, 1);
    assert_eq!(est.tracks().len(), world.objects.len());
}

#[test]
fn an_object_put_down_behind_a_tall_one_stays_where_it_stands() {
    // Generated scenario G1-0028: a sugar box put into a basket right
    // behind a mustard bottle (as the camera sees it) showed a sliver past
    // the bottle and the hand; the fit on those points had the box on its
    // side 11 cm up beside the wall, "on the table" — every pick of it then
    // closed on nothing. Nothing at rest floats: the box is where it was
    // let go, on the floor (check_identities: within 4 cm on every frame).
    let text = r#"
name = "behind the bottle"
goal = { text = "Put the food items into the red_basket.", assign = { "food" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.332, -0.473]
size = [0.241, 0.196, 0.107]

[[object]]
kind = "mustard_bottle"
at = "red_basket"

[[object]]
kind = "apple"
at = "red_basket"

[[object]]
kind = "sugar_box"
at = [0.533, -0.506]
yaw_deg = 24
"#;
    let s = Scenario::parse(text, std::path::Path::new("behind.toml")).expect("valid");
    let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    // Where the robot had put the bottle and the apple in that episode.
    let wall = objects::CONTAINERS[0].wall;
    for (label, x, y, yaw) in [
        ("mustard_bottle", 0.3318, -0.4727, 36.3_f64),
        ("apple", 0.3816, -0.5, 0.0),
    ] {
        let o = rig
            .world
            .objects
            .iter_mut()
            .find(|o| o.kind.label == label)
            .expect("in the scenario");
        o.pose = Isometry3::from_parts(
            Translation3::new(x, y, wall + o.kind.size()[2] / 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians()),
        );
    }
    rig.idle(3);
    assert_eq!(rig.est.tracks().len(), 3);
    let mut q = rig.world.q;
    let spot = Vector3::new(0.2807, -0.5018, 0.0);
    let (pick, place) = pick_place(&mut q, rig.centre_of("sugar_box"), spot);
    rig.run(&pick, 1);
    rig.run(&place, 2);
    rig.idle(10);
    let truth = rig.centre_of("sugar_box");
    let state = rig.est.state(&rig.robot, 0);
    let sugar = state
        .objects
        .iter()
        .find(|o| o.label == "sugar_box")
        .expect("tracked");
    assert_eq!(sugar.location.as_str(), "red_basket", "{sugar:?}");
    let off = (Vector3::from(sugar.pose.p) - truth).norm();
    assert!(off < 0.02, "{off:.3} m from where it stands: {sugar:?}");
}

#[test]
fn boxes_let_go_side_by_side_in_a_basket_keep_their_ids() {
    // Generated scenario G7-0381: a sugar box let go 30 cm up over a
    // basket, beside another. On the way down it hid the neighbour's lower
    // half: the neighbour's surface centroid rose, and after the release
    // each track's predicted centroid lay nearer the other's detection —
    // the two tracks swapped, one of them then fitted lying on top of the
    // other ("on the table"), and every place beside them was refused.
    // Each box keeps its ID (check_identities, every frame) and stands
    // where it was let go, on the basket's floor.
    let text = r#"
name = "side by side"
goal = { text = "Put the food items into the white_basket.", assign = { "food" = "white_basket" } }

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.656, 0.34]
size = [0.254, 0.258, 0.111]

[[object]]
kind = "sugar_box"
at = "white_basket"

[[object]]
kind = "sugar_box"
at = "white_basket"

[[object]]
kind = "sugar_box"
at = [0.549, -0.363]
yaw_deg = 58

[[object]]
kind = "baseball"
at = "white_basket"
"#;
    let s = Scenario::parse(text, std::path::Path::new("side.toml")).expect("valid");
    let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    // Where the robot had put the first two in that episode.
    let wall = objects::CONTAINERS[0].wall;
    let inside: Vec<usize> = (0..rig.world.objects.len())
        .filter(|&i| rig.world.objects[i].at != proact_sim::world::Where::Table)
        .collect();
    assert_eq!(inside.len(), 3);
    for (&i, (x, y, yaw)) in inside.iter().zip([
        (0.6033, 0.2913, -58.0_f64),
        (0.5933, 0.4151, -27.0),
        (0.7142, 0.2605, 0.0),
    ]) {
        let o = &mut rig.world.objects[i];
        o.pose = Isometry3::from_parts(
            Translation3::new(x, y, wall + o.kind.size()[2] / 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians()),
        );
    }
    rig.idle(3);
    assert_eq!(rig.est.tracks().len(), 4);
    let mut q = rig.world.q;
    let table = rig
        .world
        .objects
        .iter()
        .find(|o| o.at == proact_sim::world::Where::Table)
        .expect("on the table")
        .pose
        .translation
        .vector;
    let (pick, _) = pick_place(&mut q, table, Vector3::new(0.6561, 0.3725, 0.0));
    rig.run(&pick, 1);
    let mut q = rig.world.q;
    // Over the spot at transit height, and let go 30 cm up (above the
    // neighbours' tops, as the robot did).
    let (over, low) = (
        Vector3::new(0.6561, 0.3725, 0.32),
        Vector3::new(0.6561, 0.3725, 0.30),
    );
    let mut place = Vec::new();
    let lifted = arm::tcp(&q).translation.vector;
    line(&mut q, lifted, over, &mut place);
    line(&mut q, over, low, &mut place);
    place.push(Cmd::Open);
    line(&mut q, low, over, &mut place);
    rig.run(&place, 2);
    rig.idle(10);
    let state = rig.est.state(&rig.robot, 0);
    for o in &rig.world.objects {
        let truth = o.pose.translation.vector;
        let seen = state
            .objects
            .iter()
            .min_by(|a, b| {
                let d = |p: [f64; 3]| (Vector3::from(p) - truth).norm();
                d(a.pose.p).total_cmp(&d(b.pose.p))
            })
            .expect("tracked");
        assert_eq!(seen.location.as_str(), "white_basket", "{seen:?}");
        let off = (Vector3::from(seen.pose.p) - truth).norm();
        assert!(off < 0.02, "{off:.3} m from where it stands: {seen:?}");
    }
}

#[test]
fn an_object_in_the_hand_at_the_start_is_seen_held_where_it_hangs() {
    // Generated scenario G7-0583: a sugar box between the fingers at the
    // start. Fitted as if at rest, it slid to the table behind the robot
    // (x = -0.24 m); the hand held nothing for good, and every pick of the
    // box there closed on nothing. It is held, where it hangs.
    let text = r#"
name = "in the hand"
goal = { text = "Put the food items into the red_basket.", assign = { "food" = "red_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.554, -0.377]
size = [0.23, 0.239, 0.098]

[[object]]
kind = "sugar_box"
at = "gripper"
yaw_deg = -88

[[object]]
kind = "cube"
at = "red_basket"
yaw_deg = 89
"#;
    let s = Scenario::parse(text, std::path::Path::new("hand.toml")).expect("valid");
    let mut rig = Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    rig.idle(5);
    let state = rig.est.state(&rig.robot, 0);
    let held = state.gripper.holding.expect("something held");
    let box_ = state
        .objects
        .iter()
        .find(|o| o.id == held)
        .expect("the held object");
    assert_eq!(box_.label, "sugar_box", "{state:?}");
    // Upright, and over the TCP: how far it reaches above the fingers the
    // hand hides (the estimate may slide along the unseen part).
    let pose = proact_edge::isometry(&box_.pose);
    let up = pose.rotation * Vector3::z();
    assert!(up.z.abs() > 0.98, "tilted: {box_:?}");
    let tcp = arm::tcp(&rig.world.q).translation.vector;
    let local = pose.inverse() * Point3::from(tcp);
    let half = objects::object("sugar_box")
        .expect("kind")
        .size()
        .map(|v| v / 2.0);
    for k in 0..3 {
        assert!(
            local[k].abs() <= half[k] + 0.01,
            "the TCP is outside it: {local:?}"
        );
    }
}
