//! The ONNX segmenter end to end through ONNX Runtime, on the tiny
//! YOLO-seg model `scripts/make_tiny_yoloseg.py` writes (known outputs; see
//! its docstring). `scripts/test.sh` sets ONNX Runtime up (a project-local
//! venv with the pinned wheel), generates the model and exports
//! ORT_DYLIB_PATH, PROACT_TEST_ONNX_MODEL and PROACT_REQUIRE_ONNX=1, so in
//! CI these tests run rather than skip.

use std::path::PathBuf;

use proact_edge::perception::onnx::OnnxSegmenter;
use proact_edge::perception::segment::{FrameView, Segmenter};

fn model() -> Option<PathBuf> {
    match std::env::var_os("PROACT_TEST_ONNX_MODEL") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            assert!(
                std::env::var_os("PROACT_REQUIRE_ONNX").is_none(),
                "PROACT_REQUIRE_ONNX is set but PROACT_TEST_ONNX_MODEL is not: run scripts/setup-onnx.sh"
            );
            eprintln!(
                "skipped: no ONNX test model (eval \"$(scripts/setup-onnx.sh)\" to run this)"
            );
            None
        }
    }
}

fn frame() -> (Vec<u8>, Vec<f32>) {
    (vec![90u8; 640 * 480 * 3], vec![1.0f32; 640 * 480])
}

/// A real camera's 640 × 480 frame (no instance buffer).
fn view<'a>(rgb: &'a [u8], depth: &'a [f32]) -> FrameView<'a> {
    FrameView {
        width: 640,
        height: 480,
        rgb,
        depth,
        sim: None,
    }
}

#[test]
fn the_tiny_model_decodes_to_its_known_detections() {
    let Some(path) = model() else { return };
    let mut seg = OnnxSegmenter::load(&path, &[], 0.25, 0.5).expect("loads");
    assert_eq!(
        seg.classes,
        vec!["cube".to_owned(), "banana".to_owned()],
        "names from metadata"
    );
    let (rgb, depth) = frame();
    let view = view(&rgb, &depth);
    let dets = seg.segment(&view).expect("runs");
    let found: Vec<(&str, f32)> = dets.iter().map(|d| (d.label.as_str(), d.score)).collect();
    assert_eq!(
        found,
        vec![("cube", 0.9), ("banana", 0.7)],
        "NMS, thresholds and the empty mask"
    );
    // Masks: the whole box, in frame pixels (letterbox undone).
    let (cube, banana) = (&dets[0].mask, &dets[1].mask);
    let (u0, v0, u1, v1) = cube.bbox().expect("non-empty");
    for (got, want) in [(u0, 120), (v0, 80), (u1, 279), (v1, 239)] {
        assert!(got.abs_diff(want) <= 2, "cube box {:?}", cube.bbox());
    }
    assert!(
        cube.area().abs_diff(160 * 160) < 160 * 160 / 20,
        "{}",
        cube.area()
    );
    let (u0, v0, u1, v1) = banana.bbox().expect("non-empty");
    for (got, want) in [(u0, 380), (v0, 140), (u1, 499), (v1, 339)] {
        assert!(got.abs_diff(want) <= 2, "banana box {:?}", banana.bbox());
    }
    // Class names from config win over the metadata.
    let mut named = OnnxSegmenter::load(&path, &["a".into(), "b".into()], 0.8, 0.5).expect("loads");
    let dets = named.segment(&view).expect("runs");
    assert_eq!(dets.len(), 1, "only the 0.9 one passes a 0.8 threshold");
    assert_eq!(dets[0].label, "a");
    // A frame of the wrong size is refused.
    let bad = FrameView { width: 10, ..view };
    assert!(seg.segment(&bad).is_err());
}

#[test]
fn a_file_that_is_not_a_model_is_refused_clearly() {
    let Some(_) = model() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("garbage.onnx");
    std::fs::write(&path, b"this is not protobuf").expect("write");
    let err = OnnxSegmenter::load(&path, &[], 0.25, 0.5).expect_err("refused");
    let text = err.to_string();
    assert!(
        text.contains("garbage.onnx") && text.contains("cannot load"),
        "{text}"
    );
}

/// Models scripts/make_tiny_yoloseg.py --bad writes beside the tiny one,
/// each refused at load with an error naming the file and what was
/// expected.
#[test]
fn models_of_the_wrong_signature_are_refused_naming_what_was_expected() {
    let Some(tiny) = model() else { return };
    let dir = tiny.parent().expect("the model's folder");
    for (file, classes, expected) in [
        ("bad-dynamic.onnx", vec![], "expected a fixed [1, 3, H, W]"),
        ("bad-detect.onnx", vec![], "is this a -seg export?"),
        (
            "bad-nonames.onnx",
            vec![],
            "no `names` metadata; set perception.onnx.classes",
        ),
        (
            "bad-classes.onnx",
            vec![],
            "4 + 3 classes + 4 mask coefficients = 11",
        ),
        (
            "bad-depth.onnx",
            vec![],
            "second input \"depth\" of shape [1, 1, 32, 32]; expected `depth` of shape [1, 1, 64, 64]",
        ),
        // Names from config that do not fit the outputs either.
        (
            "tiny-yoloseg.onnx",
            vec!["a".to_owned()],
            "4 + 1 classes + 4 mask coefficients",
        ),
    ] {
        let path = dir.join(file);
        let err = OnnxSegmenter::load(&path, &classes, 0.25, 0.5).expect_err(file);
        let text = err.to_string();
        assert!(
            text.contains(file) && text.contains(expected),
            "{file}: {text}"
        );
    }
    // Without names, the same model loads with names from config.
    let named = OnnxSegmenter::load(
        &dir.join("bad-nonames.onnx"),
        &["x".into(), "y".into()],
        0.25,
        0.5,
    )
    .expect("names from config");
    assert_eq!(named.classes, vec!["x", "y"]);
}

/// An RGB-D model (a second input `depth`, as the built-in model has) gets
/// the frame's depth in metres through the letterbox, 0 in its padding:
/// the tiny RGB-D model's first cube scores 1.2 × mean(depth) (so 0.9 at
/// 1 m with the 640 × 480 frame's padding rows at 0, and 0 at depth 0).
#[test]
fn an_rgbd_model_is_fed_the_frames_depth_in_metres() {
    let Some(tiny) = model() else { return };
    let path = tiny
        .parent()
        .expect("the model's folder")
        .join("tiny-rgbd.onnx");
    let mut seg = OnnxSegmenter::load(&path, &[], 0.25, 0.5).expect("loads");
    let rgb = vec![90u8; 640 * 480 * 3];
    let score = |seg: &mut OnnxSegmenter, d: f32| {
        let depth = vec![d; 640 * 480];
        let dets = seg.segment(&view(&rgb, &depth)).expect("runs");
        dets.iter().find(|d| d.label == "cube").map(|d| d.score)
    };
    let at_1m = score(&mut seg, 1.0).expect("the cube at 1 m");
    assert!((at_1m - 0.9).abs() < 1e-3, "{at_1m}");
    // No depth measured: anchor 0 scores 0, and anchor 1's 0.8 cube, which
    // NMS removed behind it, is the one found.
    let none = score(&mut seg, 0.0).expect("anchor 1's cube");
    assert!((none - 0.8).abs() < 1e-3, "{none}");
    let near = score(&mut seg, 0.9).expect("the cube at 0.9 m");
    assert!((near - 0.81).abs() < 1e-3, "{near}");
    // A depth buffer that does not fit the frame is refused.
    let short = vec![1.0f32; 10];
    assert!(seg.segment(&view(&rgb, &short)).is_err());
}

/// A genuine Ultralytics YOLO11-seg export (random weights, made by
/// scripts/make_ultralytics_fixture.py from Ultralytics' own model config):
/// its input, its two outputs and its `names` metadata are what the loader
/// and the decoder expect. Runs where PROACT_TEST_ULTRALYTICS_MODEL names
/// the file (making it needs `ultralytics` and torch, which CI does not
/// install; see the script).
#[test]
fn a_genuine_ultralytics_export_loads_and_decodes() {
    let Some(path) = std::env::var_os("PROACT_TEST_ULTRALYTICS_MODEL") else {
        eprintln!(
            "skipped: PROACT_TEST_ULTRALYTICS_MODEL is not set (scripts/make_ultralytics_fixture.py)"
        );
        return;
    };
    // Score threshold 0: Ultralytics starts its class biases near
    // log(1e-4), so random weights score every anchor about that; at 0
    // every anchor goes through NMS and mask decoding.
    let mut seg = OnnxSegmenter::load(&PathBuf::from(path), &[], 0.0, 0.5).expect("loads");
    assert_eq!(
        seg.classes,
        vec!["cube", "banana", "mug"],
        "names from metadata"
    );
    let rgb: Vec<u8> = (0..640 * 480 * 3).map(|i| (i * 7 % 251) as u8).collect();
    let depth = vec![1.0f32; 640 * 480];
    let view = view(&rgb, &depth);
    // Random weights: whatever it finds, each detection decodes to a
    // named class, a score and a mask in the frame.
    let dets = seg.segment(&view).expect("decodes its outputs");
    assert!(
        !dets.is_empty(),
        "some of the 420 anchors have a non-empty mask"
    );
    for d in &dets {
        assert!(seg.classes.contains(&d.label));
        assert!((0.0..=1.0).contains(&d.score), "{}", d.score);
        let (_, _, u1, v1) = d.mask.bbox().expect("non-empty");
        assert!(u1 < 640 && v1 < 480);
    }
    eprintln!("{} detections from the random-weight export", dets.len());
}

/// The detector + box-prompted mask decoder path on the tiny models
/// scripts/make_tiny_prompted.py writes beside the tiny YOLO-seg one (their
/// known outputs are in its docstring): a YOLO detection export's boxes
/// prompt SAM's decoder signature (low-res logits, several candidates),
/// SAM's without low-res logits, SAM's encoder exported with its
/// preprocessing, and EfficientSAM's (every box in one call). The decoders
/// answer garbage unless the box is sent as SAM sends it (points labelled
/// 2 and 3, no mask input, orig_im_size [480, 640]).
#[test]
fn detector_boxes_prompt_sam_and_efficientsam_decoders() {
    use proact_edge::perception::prompted::{PromptedModels, PromptedSegmenter};
    let Some(tiny) = model() else { return };
    let dir = tiny.parent().expect("the model's folder");
    let (rgb, depth) = frame();
    let view = view(&rgb, &depth);
    let detector = dir.join("tiny-detect.onnx");
    for (encoder, decoder) in [
        ("tiny-sam-encoder.onnx", "tiny-sam-decoder.onnx"),
        ("tiny-sam-encoder.onnx", "tiny-sam-decoder-full.onnx"),
        ("tiny-sam-encoder-hwc.onnx", "tiny-sam-decoder.onnx"),
        ("tiny-esam-encoder.onnx", "tiny-esam-decoder.onnx"),
    ] {
        let models = PromptedModels {
            detector: Some(&detector),
            encoder: &dir.join(encoder),
            decoder: &dir.join(decoder),
        };
        let mut seg = PromptedSegmenter::load(models, &[], 0.25, 0.5)
            .unwrap_or_else(|e| panic!("{decoder}: {e}"));
        assert_eq!(seg.classes, vec!["cube", "banana"], "names from metadata");
        for round in 0..2 {
            let dets = seg.segment(&view).expect("runs");
            let found: Vec<(&str, f32)> =
                dets.iter().map(|d| (d.label.as_str(), d.score)).collect();
            assert_eq!(
                found,
                vec![("cube", 0.9), ("banana", 0.7)],
                "{decoder} (frame {round}): NMS, the threshold, the repeated mask dropped"
            );
            for (d, want) in dets.iter().zip([[120, 80, 279, 239], [380, 140, 499, 339]]) {
                let (u0, v0, u1, v1) = d.mask.bbox().expect("non-empty");
                for (got, want) in [u0, v0, u1, v1].into_iter().zip(want) {
                    assert!(
                        got.abs_diff(want) <= 2,
                        "{decoder}: {} mask box {:?}, want {want:?}",
                        d.label,
                        d.mask.bbox()
                    );
                }
                let box_area = (want[2] - want[0] + 1) * (want[3] - want[1] + 1);
                assert!(
                    (d.mask.area() as u32).abs_diff(box_area) < box_area / 20,
                    "{decoder}: {} area {} for a {box_area} box (the far blob cut off)",
                    d.label,
                    d.mask.area()
                );
            }
        }
    }
    // No box above the threshold: nothing, and the encoder need not run.
    let models = PromptedModels {
        detector: Some(&detector),
        encoder: &dir.join("tiny-sam-encoder.onnx"),
        decoder: &dir.join("tiny-sam-decoder.onnx"),
    };
    let mut strict = PromptedSegmenter::load(models, &[], 0.95, 0.5).expect("loads");
    assert!(strict.segment(&view).expect("runs").is_empty());
    // A frame of the wrong size is refused.
    let bad = FrameView { width: 10, ..view };
    assert!(strict.segment(&bad).is_err());
}

/// The built-in model is an RGB-D network: as the prompted path's detector
/// (no detector configured) it gets the frame's depth too, and its boxes on
/// a rendered frame prompt the decoder.
#[test]
fn the_built_in_rgbd_detector_prompts_a_mask_decoder() {
    use proact_edge::perception::prompted::{PromptedModels, PromptedSegmenter};
    let Some(tiny) = model() else { return };
    let dir = tiny.parent().expect("the model's folder");
    let models = PromptedModels {
        detector: None,
        encoder: &dir.join("tiny-sam-encoder.onnx"),
        decoder: &dir.join("tiny-sam-decoder.onnx"),
    };
    let mut seg = PromptedSegmenter::load(models, &[], 0.4, 0.5).expect("loads");
    let sample = proact_sim::dataset::sample(9001, 0).expect("a rendered frame");
    let f = &sample.frame;
    let view = FrameView {
        width: f.width,
        height: f.height,
        rgb: &f.rgb,
        depth: &f.depth,
        sim: None,
    };
    let dets = seg.segment(&view).expect("runs with depth");
    assert!(!dets.is_empty(), "the built-in detector finds objects");
    for d in &dets {
        assert!(
            sample.objects.iter().any(|o| o.label == d.label),
            "{} is not in the frame",
            d.label
        );
    }
}

/// Prompted models that cannot work together are refused at load, naming
/// the file and what was expected.
#[test]
fn prompted_models_of_the_wrong_signature_are_refused() {
    use proact_edge::perception::prompted::{PromptedModels, PromptedSegmenter};
    let Some(tiny) = model() else { return };
    let dir = tiny.parent().expect("the model's folder");
    let detector = dir.join("tiny-detect.onnx");
    for (det, enc, dec, file, expected) in [
        (
            "tiny-detect.onnx",
            "tiny-sam-encoder.onnx",
            "bad-decoder-signature.onnx",
            "bad-decoder-signature.onnx",
            "expected a box-prompted mask decoder: SAM's (image_embeddings, point_coords",
        ),
        (
            "tiny-detect.onnx",
            "bad-sam-encoder-pair.onnx",
            "tiny-sam-decoder.onnx",
            "bad-sam-encoder-pair.onnx",
            "not a matching pair",
        ),
        (
            "tiny-detect.onnx",
            "tiny-esam-encoder.onnx",
            "tiny-sam-decoder.onnx",
            "tiny-esam-encoder.onnx",
            "a SAM encoder takes a square [1, 3, S, S]",
        ),
        (
            "bad-dynamic.onnx",
            "tiny-sam-encoder.onnx",
            "tiny-sam-decoder.onnx",
            "bad-dynamic.onnx",
            "expected a fixed [1, 3, H, W]",
        ),
        (
            "bad-classes.onnx",
            "tiny-sam-encoder.onnx",
            "tiny-sam-decoder.onnx",
            "bad-classes.onnx",
            "4 + 3 classes + 4 mask coefficients = 11",
        ),
        (
            "tiny-detect.onnx",
            "tiny-sam-encoder.onnx",
            "missing-decoder.onnx",
            "missing-decoder.onnx",
            "no such file",
        ),
    ] {
        let d = dir.join(det);
        let models = PromptedModels {
            detector: Some(if det == "tiny-detect.onnx" {
                &detector
            } else {
                &d
            }),
            encoder: &dir.join(enc),
            decoder: &dir.join(dec),
        };
        let err = PromptedSegmenter::load(models, &[], 0.25, 0.5).expect_err(file);
        let text = err.to_string();
        assert!(
            text.contains(file) && text.contains(expected),
            "{file}: {text}"
        );
    }
    // A YOLO-seg export is a detector too (its boxes, not its masks).
    let models = PromptedModels {
        detector: Some(&tiny),
        encoder: &dir.join("tiny-sam-encoder.onnx"),
        decoder: &dir.join("tiny-sam-decoder.onnx"),
    };
    PromptedSegmenter::load(models, &[], 0.25, 0.5).expect("a -seg export's boxes");
}
