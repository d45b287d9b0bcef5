//! Rendering the Panda scene: golden images, what moves when the arm moves, both software
//! backends, and the `dpl render` command.
//!
//! Golden images live in `assets/golden/` and are compared by mean absolute difference, so
//! another rasterizer version passes but a broken camera, light or geometry fails.
//! Regenerate them only on purpose: `DPL_BLESS=1 cargo test --test render`.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_robots::panda;
use dpl_sim::render::{Camera, Frame, Renderer, RendererConfig};
use dpl_sim::scene::BoxBuilder;
use dpl_sim::{Material, World};
use dpl_testbed::scene::{CameraKind, panda_on_table};
use std::path::{Path, PathBuf};

/// Largest mean absolute difference per channel (0–255) a golden comparison accepts.
const TOLERANCE: f64 = 4.0;

fn renderer() -> Renderer {
    Renderer::new(RendererConfig::default())
        .expect("a graphics adapter (install mesa-vulkan-drivers)")
}

fn golden_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/golden")
        .join(name)
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| f64::from(x.abs_diff(y)))
        .sum::<f64>()
        / a.len() as f64
}

fn check_golden(name: &str, frame: &Frame) {
    let path = golden_path(name);
    if std::env::var_os("DPL_BLESS").is_some() {
        frame.to_image().save(&path).unwrap();
        eprintln!("blessed {}", path.display());
        return;
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "golden image {} unreadable ({e}); DPL_BLESS=1 writes it",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!(
        (golden.width(), golden.height()),
        (frame.width(), frame.height()),
        "{name}: size differs from the golden image"
    );
    let diff = mean_abs_diff(golden.as_raw(), frame.as_raw());
    if diff > TOLERANCE {
        let out = std::env::temp_dir().join(format!("actual-{name}"));
        frame.to_image().save(&out).unwrap();
        panic!(
            "{name}: mean absolute difference {diff:.2} > {TOLERANCE} (actual frame written to {})",
            out.display()
        );
    }
}

const POSE: [f64; 7] = [0.5, -0.3, 0.2, -2.0, 0.1, 1.8, -0.4];

fn with_red_cube(world: &mut World) {
    let (_, c) = BoxBuilder::cube(0.05, 0.1)
        .position([0.5, 0.1, 0.025])
        .build(world);
    world
        .visuals_mut()
        .set_material(c, Material::solid(0.8, 0.05, 0.05));
}

#[test]
fn golden_panda_ready_task_camera() {
    let (world, _) = panda_on_table(&panda::READY).unwrap();
    let frame = renderer()
        .render(&world, &CameraKind::Task.camera(64))
        .unwrap();
    check_golden("panda_ready_task_64.png", &frame);
}

#[test]
fn golden_panda_pose_birdseye_with_cube() {
    let (mut world, _) = panda_on_table(&POSE).unwrap();
    with_red_cube(&mut world);
    let frame = renderer()
        .render(&world, &CameraKind::Birdseye.camera(128))
        .unwrap();
    check_golden("panda_pose_birdseye_128.png", &frame);
}

/// A tile of a tiled render is byte for byte the single-camera frame of its scene, at any
/// position among any other tiles: the task scenes at distinct placements and the
/// golden scenes, rendered alone, tiled, tiled in reverse and as a subset.
#[test]
fn golden_tiles_are_the_single_camera_frames() {
    let mut scenes: Vec<(World, Camera)> = Vec::new();
    for (k, task) in dpl_tasks::tasks().into_iter().enumerate() {
        let placement = dpl_tasks::Placement {
            dx: 0.02 * k as f64 - 0.02,
            dy: 0.015 - 0.01 * k as f64,
            yaw: 0.0,
            split: dpl_tasks::Split::Evaluation,
        };
        let scene = task.build(&placement, 3 + k as u64).unwrap();
        scenes.push((scene.world, task.camera(64)));
    }
    let (ready, _) = panda_on_table(&panda::READY).unwrap();
    let ready_at = scenes.len();
    scenes.push((ready, CameraKind::Task.camera(64)));
    let (mut posed, _) = panda_on_table(&POSE).unwrap();
    with_red_cube(&mut posed);
    scenes.push((posed, CameraKind::Birdseye.camera(64)));
    let mut r = renderer();
    let single: Vec<Frame> = scenes
        .iter()
        .map(|(w, c)| r.render(w, c).unwrap())
        .collect();
    check_golden("panda_ready_task_64.png", &single[ready_at]);
    let views: Vec<(&World, &Camera)> = scenes.iter().map(|(w, c)| (w, c)).collect();
    let tiled = r.render_tiles(&views).unwrap();
    let reversed: Vec<_> = views.iter().rev().copied().collect();
    let mut tiled_reversed = r.render_tiles(&reversed).unwrap();
    tiled_reversed.reverse();
    let subset = r.render_tiles(&[views[4], views[1]]).unwrap();
    for (k, frame) in single.iter().enumerate() {
        assert!(tiled[k] == *frame, "tile {k} differs from its single frame");
        assert!(
            tiled_reversed[k] == *frame,
            "tile {k} (reversed order) differs"
        );
    }
    assert!(subset[0] == single[4] && subset[1] == single[1]);
    // The tiles are five different images, not one repeated.
    for k in 1..single.len() {
        assert!(
            single[k] != single[k - 1],
            "scenes {k} and {} render alike",
            k - 1
        );
    }
    // And a fresh renderer's single frame is the same again.
    assert!(renderer().render(views[2].0, views[2].1).unwrap() == single[2]);
}

/// The golden comparison is sensitive: a camera moved by a few centimetres fails it.
#[test]
fn golden_comparison_detects_a_moved_camera() {
    let (world, _) = panda_on_table(&panda::READY).unwrap();
    let mut cam = CameraKind::Task.camera(64);
    cam.eye[1] += 0.1;
    let frame = renderer().render(&world, &cam).unwrap();
    let golden = image::open(golden_path("panda_ready_task_64.png"))
        .unwrap()
        .to_rgb8();
    let diff = mean_abs_diff(golden.as_raw(), frame.as_raw());
    assert!(
        diff > TOLERANCE,
        "a moved camera should not match the golden image (diff {diff:.2})"
    );
}

/// Moving the arm changes the pixels around the arm and leaves the empty background alone.
#[test]
fn moving_the_arm_changes_only_the_arm_region() {
    let cam = Camera::new(
        [1.6, 0.0, 0.9],
        [0.3, 0.0, 0.35],
        [0.0, 0.0, 1.0],
        50.0,
        96,
        96,
    );
    let mut r = renderer();
    let (a, _) = panda_on_table(&panda::READY).unwrap();
    let mut q = panda::READY;
    q[0] = 0.6;
    let (b, _) = panda_on_table(&q).unwrap();
    let fa = r.render(&a, &cam).unwrap();
    let fb = r.render(&b, &cam).unwrap();
    let mut changed = 0;
    for y in 0..96 {
        for x in 0..96 {
            if fa.pixel(x, y) != fb.pixel(x, y) {
                changed += 1;
            }
        }
    }
    assert!(
        changed > 100,
        "turning joint 1 should change the image ({changed} pixels)"
    );
    // Top corners show only the background in both frames.
    for (x, y) in [(0, 0), (95, 0), (2, 3), (93, 2)] {
        assert_eq!(
            fa.pixel(x, y),
            fb.pixel(x, y),
            "background pixel ({x},{y}) changed"
        );
    }
    // The hand's projected position changed colour (the arm left or arrived there).
    let model = panda::model().unwrap();
    let chain = model.tree().chain_to(panda::HAND_FRAME).unwrap();
    let hand = model
        .tree()
        .chain_fk(&chain, &panda::READY)
        .translation
        .vector;
    let [px, py] = cam.project([hand.x, hand.y, hand.z]).unwrap();
    assert_ne!(
        fa.pixel(px as u32, py as u32),
        fb.pixel(px as u32, py as u32)
    );
}

fn dpl(args: &[&str], backend: Option<&str>) -> std::process::Output {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_dpl"));
    cmd.args(args);
    if let Some(b) = backend {
        cmd.env("WGPU_BACKEND", b);
    }
    cmd.output().unwrap()
}

/// `dpl render` writes PNGs through Vulkan (lavapipe) and GL (EGL llvmpipe) alike, and the
/// two agree within the golden tolerance.
#[test]
fn render_command_on_both_software_backends() {
    let dir = tempfile::tempdir().unwrap();
    let mut frames = Vec::new();
    for backend in ["vulkan", "gl"] {
        let out = dir.path().join(format!("{backend}.png"));
        let o = dpl(
            &["render", "--camera", "task", "--out", out.to_str().unwrap()],
            Some(backend),
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{backend}: {stderr}");
        assert!(
            stderr.contains(&format!("on {backend}")),
            "{backend}: {stderr}"
        );
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (64, 64));
        frames.push(img);
    }
    let diff = mean_abs_diff(frames[0].as_raw(), frames[1].as_raw());
    assert!(
        diff <= TOLERANCE,
        "vulkan and gl frames differ by {diff:.2}"
    );
    let golden = image::open(golden_path("panda_ready_task_64.png"))
        .unwrap()
        .to_rgb8();
    assert!(mean_abs_diff(golden.as_raw(), frames[1].as_raw()) <= TOLERANCE);
}

#[test]
fn render_command_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let out = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["render", "--size", "0", "--out", out], "width 0"),
        (
            vec!["render", "--size", "2048", "--out", out],
            "between 1 and 1024",
        ),
        (
            vec!["render", "--q", "0,0,0", "--out", out],
            "7 arm joint positions",
        ),
        (
            vec!["render", "--q", "0,0,0,0.5,0,0,0", "--out", out],
            "outside its limits",
        ),
        (
            vec!["render", "--out", "/no/such/dir/x.png"],
            "/no/such/dir/x.png",
        ),
    ] {
        let o = dpl(&args, None);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && !stderr.contains("panicked"),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains(needle),
            "{args:?}: `{stderr}` should mention `{needle}`"
        );
    }
    let none = dpl(&["render", "--out", out], Some("dx12"));
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(!none.status.success());
    assert!(
        stderr.contains("no graphics adapter") && stderr.contains("mesa-vulkan-drivers"),
        "{stderr}"
    );
    assert!(!Path::new(out).exists(), "no file is written on error");
}
