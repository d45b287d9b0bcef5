//! The off-screen renderer on primitive scenes: projection geometry, determinism,
//! shadows, bad input.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_sim::render::{Camera, Frame, MAX_SIZE, RenderError, Renderer, RendererConfig};
use dpl_sim::scene::{BoxBuilder, TableBuilder};
use dpl_sim::{Material, World, WorldBuilder};

fn renderer() -> Renderer {
    Renderer::new(RendererConfig::default())
        .expect("a graphics adapter (install mesa-vulkan-drivers)")
}

fn is_red(p: [u8; 3]) -> bool {
    i32::from(p[0]) > i32::from(p[1]) + 50 && i32::from(p[0]) > i32::from(p[2]) + 50
}

fn centroid(frame: &Frame, pred: impl Fn([u8; 3]) -> bool) -> Option<[f64; 2]> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..frame.height() {
        for x in 0..frame.width() {
            if pred(frame.pixel(x, y)) {
                sx += f64::from(x) + 0.5;
                sy += f64::from(y) + 0.5;
                n += 1.0;
            }
        }
    }
    (n > 0.0).then(|| [sx / n, sy / n])
}

fn cube_world(at: [f64; 3], edge: f64) -> World {
    let mut world = WorldBuilder::new().build().unwrap();
    let (_, c) = BoxBuilder::cube(edge, 0.1).position(at).build(&mut world);
    world
        .visuals_mut()
        .set_material(c, Material::solid(0.9, 0.0, 0.0));
    world
}

/// A red cube placed at a known point appears where the camera projection puts it.
#[test]
fn cube_appears_at_the_projected_pixel() {
    let mut r = renderer();
    let cameras = [
        Camera::new(
            [1.0, 0.3, 0.8],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            45.0,
            64,
            64,
        ),
        Camera::new(
            [-0.5, -1.2, 0.4],
            [0.1, 0.1, 0.1],
            [0.0, 0.0, 1.0],
            60.0,
            96,
            64,
        ),
        Camera::new(
            [0.2, 0.0, 1.5],
            [0.2, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            40.0,
            64,
            64,
        ),
    ];
    let points = [[0.0, 0.0, 0.0], [0.15, -0.1, 0.05], [0.3, 0.12, 0.1]];
    for cam in cameras {
        for p in points {
            let world = cube_world(p, 0.04);
            let frame = r.render(&world, &cam).unwrap();
            let expected = cam.project(p).unwrap();
            let found = centroid(&frame, is_red)
                .unwrap_or_else(|| panic!("cube at {p:?} not visible from {cam:?}"));
            let err = ((found[0] - expected[0]).powi(2) + (found[1] - expected[1]).powi(2)).sqrt();
            assert!(
                err <= 1.0,
                "cube at {p:?}: pixel {found:?}, projection {expected:?} ({err:.2} px)"
            );
        }
    }
}

/// A red cube on a table and a 64×64 camera looking at it.
fn cube_on_table() -> (World, Camera) {
    let mut world = cube_world([0.4, 0.0, 0.1], 0.05);
    TableBuilder::new().build(&mut world);
    let cam = Camera::new(
        [1.2, 0.4, 0.7],
        [0.35, 0.0, 0.05],
        [0.0, 0.0, 1.0],
        45.0,
        64,
        64,
    );
    (world, cam)
}

/// Rendering the same state twice gives identical bytes; the renderer is reused.
#[test]
fn rendering_is_deterministic() {
    let mut r = renderer();
    let (world, cam) = cube_on_table();
    let a = r.render(&world, &cam).unwrap();
    let b = r.render(&world, &cam).unwrap();
    assert_eq!(a.as_raw(), b.as_raw());
    let mut fresh = renderer();
    assert_eq!(fresh.render(&world, &cam).unwrap().as_raw(), a.as_raw());
    // A different size reuses nothing stale.
    let big = r.render(&world, &cam.with_size(128, 96)).unwrap();
    assert_eq!(
        (big.width(), big.height(), big.as_raw().len()),
        (128, 96, 128 * 96 * 3)
    );
    assert_eq!(r.render(&world, &cam).unwrap().as_raw(), a.as_raw());
}

/// Renderers built on several threads at once (as `dpl reproduce`'s workers build one per
/// job), each rendering at two sizes in turn, give the frames a renderer alone gives.
#[test]
fn renderers_built_on_threads_at_once_render_the_same_frames() {
    let (world, cam) = cube_on_table();
    let sizes = [(64, 64), (32, 32), (64, 64)];
    let mut alone = renderer();
    let expected: Vec<Vec<u8>> = sizes
        .iter()
        .map(|&(w, h)| {
            alone
                .render(&world, &cam.with_size(w, h))
                .unwrap()
                .as_raw()
                .to_vec()
        })
        .collect();
    let start = std::sync::Barrier::new(4);
    std::thread::scope(|s| {
        let threads: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    let (world, _) = cube_on_table();
                    start.wait();
                    let mut r = renderer();
                    sizes
                        .iter()
                        .map(|&(w, h)| {
                            r.render(&world, &cam.with_size(w, h))
                                .unwrap()
                                .as_raw()
                                .to_vec()
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for t in threads {
            assert!(t.join().unwrap() == expected, "a thread's frames differ");
        }
    });
}

/// Renderers built, used and dropped on two threads, one after another, while a third
/// renders without pause (as a worker's demonstrations end beside another's): every frame
/// of every renderer is the frame a renderer alone gives.
#[test]
fn renderers_dropped_while_another_renders_change_none_of_its_frames() {
    let (world, cam) = cube_on_table();
    let expected = renderer().render(&world, &cam).unwrap().as_raw().to_vec();
    let churned = std::sync::atomic::AtomicBool::new(false);
    let same_as_alone = |r: &mut Renderer, world: &World| {
        r.render(world, &cam).unwrap().as_raw() == expected.as_slice()
    };
    std::thread::scope(|s| {
        let steady = s.spawn(|| {
            let (world, _) = cube_on_table();
            let mut r = renderer();
            let mut frames = 0;
            while !churned.load(std::sync::atomic::Ordering::Acquire) || frames == 0 {
                assert!(same_as_alone(&mut r, &world), "frame {frames} differs");
                frames += 1;
            }
        });
        let churn: Vec<_> = (0..2)
            .map(|_| {
                s.spawn(|| {
                    let (world, _) = cube_on_table();
                    for round in 0..4 {
                        let mut r = renderer();
                        for _ in 0..3 {
                            assert!(same_as_alone(&mut r, &world), "round {round} differs");
                        }
                    }
                })
            })
            .collect();
        for t in churn {
            t.join().unwrap();
        }
        churned.store(true, std::sync::atomic::Ordering::Release);
        steady.join().unwrap();
    });
}

/// Asserts two frames are byte for byte the same, naming how many bytes differ.
fn same(a: &Frame, b: &Frame, what: &str) {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()), "{what}");
    let differ = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        differ == 0,
        "{what}: {differ} of {} bytes differ",
        a.as_raw().len()
    );
}

/// Tiles rendered together are the frames rendered alone, with and without MSAA, as
/// the number of tiles grows and shrinks; tiles of different sizes are refused.
#[test]
fn tiles_are_the_frames_rendered_alone() {
    let worlds: Vec<World> = (0..5)
        .map(|k| {
            let mut w = cube_world([0.3 + 0.04 * f64::from(k), 0.03 * f64::from(k), 0.1], 0.05);
            TableBuilder::new().build(&mut w);
            w
        })
        .collect();
    let cameras: Vec<Camera> = (0..5)
        .map(|k| {
            Camera::new(
                [1.2, 0.4 - 0.2 * f64::from(k), 0.7],
                [0.35, 0.0, 0.05],
                [0.0, 0.0, 1.0],
                45.0,
                48,
                40,
            )
        })
        .collect();
    for msaa in [4, 1] {
        let mut r = Renderer::new(RendererConfig {
            msaa,
            ..RendererConfig::default()
        })
        .unwrap();
        let alone: Vec<Frame> = worlds
            .iter()
            .zip(&cameras)
            .map(|(w, c)| r.render(w, c).unwrap())
            .collect();
        let views: Vec<(&World, &Camera)> = worlds.iter().zip(&cameras).collect();
        let together = r.render_tiles(&views).unwrap();
        for (k, (t, a)) in together.iter().zip(&alone).enumerate() {
            same(t, a, &format!("msaa {msaa}, tile {k} of 5"));
        }
        // Fewer tiles than the targets hold, in another order, then one alone again.
        let two = r.render_tiles(&[views[3], views[0]]).unwrap();
        same(&two[0], &alone[3], &format!("msaa {msaa}, tile 0 of 2"));
        same(&two[1], &alone[0], &format!("msaa {msaa}, tile 1 of 2"));
        same(
            &r.render(&worlds[2], &cameras[2]).unwrap(),
            &alone[2],
            "alone again",
        );
    }
    let mut r = renderer();
    assert!(r.render_tiles(&[]).unwrap().is_empty());
    let small = cameras[1].with_size(32, 32);
    let err = r
        .render_tiles(&[(&worlds[0], &cameras[0]), (&worlds[1], &small)])
        .unwrap_err();
    assert!(
        matches!(err, RenderError::TileSize { tile: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("32x32"), "{err}");
}

/// A cube between the light and the table darkens the table: there is a shadow.
#[test]
fn objects_cast_shadows() {
    let mut r = renderer();
    let config = *r.config();
    let top_view = Camera::new(
        [0.35, 0.0, 1.6],
        [0.35, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        40.0,
        64,
        64,
    );
    let mut empty = WorldBuilder::new().build().unwrap();
    let t = TableBuilder::new().build(&mut empty);
    empty
        .visuals_mut()
        .set_material(t.collider, Material::solid(0.8, 0.8, 0.8));
    let base = r.render(&empty, &top_view).unwrap();
    let mut with_cube = WorldBuilder::new().build().unwrap();
    let t = TableBuilder::new().build(&mut with_cube);
    with_cube
        .visuals_mut()
        .set_material(t.collider, Material::solid(0.8, 0.8, 0.8));
    BoxBuilder::cube(0.1, 0.1)
        .position([0.35, 0.0, 0.2])
        .build(&mut with_cube);
    let shaded = r.render(&with_cube, &top_view).unwrap();
    // The shadow falls along the light direction from the cube, onto the table.
    let d = config.light_dir;
    let s = 0.2 / -d[2] as f64;
    let spot = [0.35 + f64::from(d[0]) * s, f64::from(d[1]) * s, 0.0];
    let [px, py] = top_view.project(spot).unwrap();
    let (x, y) = (px as u32, py as u32);
    let lum = |p: [u8; 3]| p.iter().map(|&v| u32::from(v)).sum::<u32>();
    assert!(
        lum(shaded.pixel(x, y)) + 60 < lum(base.pixel(x, y)),
        "table at the shadow spot: {:?} with the cube vs {:?} without",
        shaded.pixel(x, y),
        base.pixel(x, y)
    );
}

/// Bad cameras are clear errors, not panics.
#[test]
fn bad_cameras_are_rejected() {
    let mut r = renderer();
    let world = cube_world([0.0; 3], 0.05);
    let ok = Camera::new(
        [1.0, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        45.0,
        64,
        64,
    );
    let cases: Vec<(Camera, &str)> = vec![
        (ok.with_size(0, 64), "width 0"),
        (ok.with_size(64, MAX_SIZE + 1), "height 1025"),
        (
            Camera {
                up: [-1.0, 0.0, -1.0],
                ..ok
            },
            "looks along its up vector",
        ),
        (
            Camera {
                target: ok.eye,
                ..ok
            },
            "eye and target coincide",
        ),
        (
            Camera {
                fov_y_deg: 0.0,
                ..ok
            },
            "field of view",
        ),
        (
            Camera {
                eye: [f64::NAN, 0.0, 0.0],
                ..ok
            },
            "not finite",
        ),
    ];
    for (cam, needle) in cases {
        let err = r.render(&world, &cam).unwrap_err();
        assert!(matches!(
            err,
            RenderError::BadSize { .. } | RenderError::BadCamera(_)
        ));
        assert!(
            err.to_string().contains(needle),
            "`{err}` should mention `{needle}`"
        );
    }
    // The renderer still works afterwards.
    r.render(&world, &ok).unwrap();
}

/// Frames convert to images, PNG and animated GIF files that read back.
#[test]
fn frames_write_png_and_gif() {
    use dpl_sim::render::{save_gif, save_png};
    let mut r = renderer();
    let dir = tempfile::tempdir().unwrap();
    let cam = Camera::new(
        [1.0, 0.3, 0.8],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        45.0,
        48,
        32,
    );
    let mut images = Vec::new();
    for k in 0..3 {
        let world = cube_world([0.05 * f64::from(k), 0.0, 0.0], 0.05);
        let frame = r.render(&world, &cam).unwrap();
        assert_eq!(frame.as_raw().len(), 48 * 32 * 3, "[H, W, 3] bytes");
        let image = frame.to_image();
        assert_eq!(image.get_pixel(5, 7).0, frame.pixel(5, 7));
        images.push(image);
    }
    let png = dir.path().join("a.png");
    save_png(&images[0], &png).unwrap();
    assert_eq!(image::open(&png).unwrap().to_rgb8(), images[0]);
    let gif = dir.path().join("a.gif");
    save_gif(&images, 100, &gif).unwrap();
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap();
    use image::AnimationDecoder;
    assert_eq!(decoder.into_frames().count(), 3);
    let err = save_png(&images[0], dir.path().join("missing/dir/a.png")).unwrap_err();
    assert!(err.to_string().contains("missing/dir/a.png"), "{err}");
    assert!(save_gif(&[], 100, dir.path().join("empty.gif")).is_err());
}

/// The adapter a result records (probed without a device) is the one a renderer opens.
#[test]
fn the_probed_adapter_is_the_renderers() {
    let probed = dpl_sim::render::adapter_summary().unwrap();
    assert_eq!(&probed, renderer().adapter());
    let shown = probed.to_string();
    assert!(
        shown.starts_with(&probed.name) && shown.contains(&probed.backend),
        "{shown}"
    );
}

/// Regression (a signal 11 inside Mesa's `swrast_dri.so`, GL llvmpipe, while two
/// selections rendered on two threads): on GL, renderers on three threads at once — built,
/// rendering a moving cube, dropped and built again — give byte for byte the frames one
/// renderer gives alone. Runs [`frames_on_threads_match_one_renderers`] in a child process
/// of this test binary with `WGPU_BACKEND=gl` (the variable is read when a renderer
/// picks its adapter, so it is set for a whole process).
#[test]
fn gl_renderers_on_threads_at_once_render_the_frames_one_gives_alone() {
    let exe = std::env::current_exe().unwrap();
    let out = std::process::Command::new(exe)
        .args([
            "--exact",
            "frames_on_threads_match_one_renderers",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("WGPU_BACKEND", "gl")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("1 passed"), "{stdout}");
    assert!(stdout.contains("on gl"), "not rendered on GL: {stdout}");
}

/// A cube at step `k` of a slide along y, on the table.
fn sliding_cube(k: usize) -> World {
    let mut world = cube_world([0.4, -0.15 + 0.01 * k as f64, 0.1], 0.05);
    TableBuilder::new().build(&mut world);
    world
}

/// Three threads, each twice building a renderer, rendering 30 steps of a sliding cube
/// and dropping it, match one renderer alone frame for frame (the backend is the
/// process's: run by the GL test above).
#[test]
#[ignore = "run by gl_renderers_on_threads_at_once_render_the_frames_one_gives_alone in a process of its own"]
fn frames_on_threads_match_one_renderers() {
    const STEPS: usize = 30;
    let (_, cam) = cube_on_table();
    let mut alone = renderer();
    println!("on {}", alone.adapter().backend);
    let expected: Vec<Vec<u8>> = (0..STEPS)
        .map(|k| {
            alone
                .render(&sliding_cube(k), &cam)
                .unwrap()
                .as_raw()
                .to_vec()
        })
        .collect();
    drop(alone);
    let start = std::sync::Barrier::new(3);
    std::thread::scope(|s| {
        let threads: Vec<_> = (0..3)
            .map(|t| {
                let (start, expected, cam) = (&start, &expected, &cam);
                s.spawn(move || {
                    let worlds: Vec<World> = (0..STEPS).map(sliding_cube).collect();
                    start.wait();
                    for round in 0..2 {
                        let mut r = renderer();
                        for (k, world) in worlds.iter().enumerate() {
                            let frame = r.render(world, cam).unwrap();
                            assert!(
                                frame.as_raw() == expected[k].as_slice(),
                                "thread {t}, round {round}, step {k} differs"
                            );
                        }
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
    });
}
