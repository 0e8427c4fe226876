//! The built-in learned segmenter (edge/models/proact-seg.onnx, trained by
//! scripts/train_segmenter.py on `proact dataset --seed 1` frames) on frames
//! of another seed, held back from training: masks and labels against the
//! renderer's truth, through the edge's own decoder. The same measure on
//! the tiny constant-output model (scripts/make_tiny_yoloseg.py) fails the
//! thresholds, so passing says something about the network.
//!
//! Needs ONNX Runtime: `scripts/test.sh` sets it up and exports
//! PROACT_REQUIRE_ONNX=1, so in CI this runs rather than skips.

use std::path::PathBuf;

use proact_edge::perception::mask::Mask;
use proact_edge::perception::onnx::{self, OnnxSegmenter};
use proact_edge::perception::segment::{Detection, FrameView, Segmenter};
use proact_sim::dataset;

/// Not seed 1 (training) nor 2 (the script's validation split is seed 1's
/// every tenth frame): frames the model never saw.
const HELD_BACK_SEED: u64 = 9001;
const FRAMES: u32 = 24;

fn runtime() -> bool {
    if std::env::var_os("ORT_DYLIB_PATH").is_some() {
        return true;
    }
    assert!(
        std::env::var_os("PROACT_REQUIRE_ONNX").is_none(),
        "PROACT_REQUIRE_ONNX is set but ORT_DYLIB_PATH is not: run scripts/setup-onnx.sh"
    );
    eprintln!("skipped: no ONNX Runtime (eval \"$(scripts/setup-onnx.sh)\" to run this)");
    false
}

#[derive(Debug, Default)]
struct Score {
    objects: usize,
    /// True objects some detection covers with mask IoU ≥ 0.5.
    found: usize,
    /// Of those, the detection's label is the object's kind.
    labelled: usize,
    iou_sum: f64,
    /// Detections that cover no object at IoU ≥ 0.5.
    spurious: usize,
    /// Each spurious detection, for the failure message.
    what: Vec<String>,
}

impl Score {
    fn recall(&self) -> f64 {
        self.found as f64 / self.objects.max(1) as f64
    }
    fn label_accuracy(&self) -> f64 {
        self.labelled as f64 / self.found.max(1) as f64
    }
    fn mean_iou(&self) -> f64 {
        self.iou_sum / self.found.max(1) as f64
    }
}

fn score(seg: &mut dyn Segmenter) -> Score {
    let mut s = Score::default();
    for k in 0..FRAMES {
        let sample = dataset::sample(HELD_BACK_SEED, k).expect("a held-back frame");
        let f = &sample.frame;
        let view = FrameView {
            width: f.width,
            height: f.height,
            rgb: &f.rgb,
            depth: &f.depth,
            sim: None,
        };
        let dets: Vec<Detection> = seg.segment(&view).expect("segments");
        let mut used = vec![false; dets.len()];
        for o in &sample.objects {
            s.objects += 1;
            let truth = Mask::from_indices(f.width, f.height, o.pixels.clone());
            let best = dets
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, d)| (i, d.mask.iou(&truth)))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, iou)) = best
                && iou >= 0.5
            {
                used[i] = true;
                s.found += 1;
                s.iou_sum += iou;
                s.labelled += usize::from(dets[i].label == o.label);
            }
        }
        for (i, d) in dets.iter().enumerate().filter(|(i, _)| !used[*i]) {
            s.spurious += 1;
            // What it is: a second mask of a found object, a piece of one,
            // or nothing there.
            let (truth, iou) = sample
                .objects
                .iter()
                .map(|o| {
                    let t = Mask::from_indices(f.width, f.height, o.pixels.clone());
                    (o.label, d.mask.iou(&t))
                })
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or(("nothing", 0.0));
            let twin = dets
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, e)| e.mask.iou(&d.mask))
                .fold(0.0, f64::max);
            s.what.push(format!(
                "frame {k}: {} {:.2}, {} px, best IoU {iou:.2} with a {truth}, {twin:.2} with another detection",
                d.label,
                d.score,
                d.mask.area()
            ));
        }
    }
    s
}

#[test]
fn the_built_in_model_segments_frames_it_never_saw() {
    if !runtime() {
        return;
    }
    let mut seg =
        OnnxSegmenter::builtin(&[], onnx::SCORE_THRESHOLD, 0.5).expect("the built-in model loads");
    assert_eq!(
        seg.classes,
        dataset::classes(),
        "class names from the model's metadata, in the dataset's order"
    );
    let s = score(&mut seg);
    eprintln!(
        "built-in model, {FRAMES} held-back frames: {} objects, recall {:.3}, label accuracy {:.3}, mean mask IoU {:.3}, {} spurious detections",
        s.objects,
        s.recall(),
        s.label_accuracy(),
        s.mean_iou(),
        s.spurious
    );
    for w in &s.what {
        eprintln!("  spurious: {w}");
    }
    assert!(s.objects >= 100, "{} objects", s.objects);
    assert!(s.recall() >= RECALL, "recall {:.3}", s.recall());
    assert!(
        s.label_accuracy() >= LABELS,
        "label accuracy {:.3}",
        s.label_accuracy()
    );
    assert!(s.mean_iou() >= IOU, "mean mask IoU {:.3}", s.mean_iou());
    assert!(
        s.spurious <= SPURIOUS,
        "{} spurious detections in {FRAMES} frames:\n{}",
        s.spurious,
        s.what.join("\n")
    );
    // The constant model (two fixed boxes, whatever the image) fails the
    // same thresholds.
    if let Some(tiny) = std::env::var_os("PROACT_TEST_ONNX_MODEL") {
        let mut c = OnnxSegmenter::load(&PathBuf::from(tiny), &[], 0.25, 0.5).expect("loads");
        let t = score(&mut c);
        assert!(
            t.recall() < RECALL || t.label_accuracy() < LABELS || t.mean_iou() < IOU,
            "{t:?}"
        );
    }
}

/// Thresholds: below what the shipped model measures on these frames
/// (the RGB-D model: recall 0.969, labels 0.994, mean IoU 0.913, 3 false
/// detections in 24 frames; docs/perception.md), above what a model that
/// ignores the image gets.
const RECALL: f64 = 0.95;
const LABELS: f64 = 0.97;
const IOU: f64 = 0.85;
/// False detections allowed in the [`FRAMES`] frames.
const SPURIOUS: usize = 6;

/// Runs `proact eval` at episode level on the scenarios in `dir` with the
/// built-in model; the eval JSON.
fn eval_on_pixels(dir: &std::path::Path) -> serde_json::Value {
    let json = dir.join("eval.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_proact"))
        .env_remove("RUST_LOG")
        .arg("eval")
        .arg("--scenarios")
        .arg(dir)
        .args(["--level", "episode", "--trials", "1", "--quiet"])
        .args(["--set", "perception.segmenter=\"onnx\""])
        .arg("--out")
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(&json).expect("eval.json")).expect("JSON")
}

/// Generated G3-0024 (`proact scenarios --generate 40 --seed 3`): the
/// network takes a piece of the red basket's wall for an apple, again and
/// again. Fitted, the apple's place shows nothing of it in depth; when it
/// was made an object anyway, the removal test took it away 0.27 s later and
/// the next detection brought it back: 647 additions, removals and replans,
/// and the episode never finished. A detection that depth contradicts is no
/// object. Then (session 28, the initial scene over five frames shifting
/// every later moment) another corner of the basket made an apple fitted
/// into both walls, whose pick was refused four times: what lies on a
/// container's walls is the wall. And (session 31, the RGB-D model) a
/// tennis ball read on the banana the robot had put in a basket, fitted into
/// it: each blocked the other's pick until the episode was given up — a new
/// object does not stand inside a tracked one.
#[test]
fn a_detection_depth_contradicts_does_not_come_and_go() {
    if !runtime() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/data/G3-0024.toml"),
        dir.path().join("G3-0024.toml"),
    )
    .expect("scenario copied");
    let v = eval_on_pixels(dir.path());
    let s = &v["scenarios"][0];
    let replans = s["replans"].as_f64().expect("a number");
    let false_reports = s["false_detections"].as_f64().expect("a number");
    assert!(replans <= 20.0, "{replans} replans: {s}");
    assert!(false_reports <= 20.0, "{false_reports} false reports: {s}");
    assert_eq!(s["success_rate"].as_f64(), Some(100.0), "{s}");
}

/// Generated G3-0031 (`proact scenarios --generate 40 --seed 3`, a copy in
/// tests/data): the network takes the white hand for a baseball, 11 cm
/// from the TCP, resting on the sugar box below it; made an object, it was
/// removed a quarter-second later and found again as the stopped pick was
/// tried again — 48 false reports and 49 replans in a 75 s episode. What
/// lies on the robot's hand is the robot.
#[test]
fn the_robots_hand_taken_for_a_ball_is_no_object() {
    if !runtime() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/data/G3-0031.toml"),
        dir.path().join("G3-0031.toml"),
    )
    .expect("scenario copied");
    let v = eval_on_pixels(dir.path());
    let s = &v["scenarios"][0];
    let replans = s["replans"].as_f64().expect("a number");
    let false_reports = s["false_detections"].as_f64().expect("a number");
    assert!(replans <= 8.0, "{replans} replans: {s}");
    assert!(false_reports <= 5.0, "{false_reports} false reports: {s}");
    assert_eq!(s["success_rate"].as_f64(), Some(100.0), "{s}");
}

/// S2, S4, S5 and S7 closed loop at episode level with the built-in model
/// in place of the sim segmenter: perception from the rendered pixels
/// alone. S4's added baseball lands in the white basket, white on white and
/// half behind its wall: the RGB model never found it (S4 0 %); the RGB-D
/// one sees it stand out of the floor in depth.
#[test]
fn s2_s4_s5_and_s7_reach_their_goals_on_the_learned_segmenter() {
    if !runtime() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for s in ["S2", "S4", "S5", "S7"] {
        std::fs::copy(
            root.join(format!("config/scenarios/{s}.toml")),
            dir.path().join(format!("{s}.toml")),
        )
        .expect("scenario copied");
    }
    let v = eval_on_pixels(dir.path());
    let success = v["average"]["success_rate"].as_f64().expect("a number");
    assert_eq!(success, 100.0, "{v}");
}
