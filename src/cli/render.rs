//! `dpl render`: one frame of the scene to a PNG.

use anyhow::{Context, bail};
use clap::Args;
use dpl_robots::panda;
use dpl_sim::render::{Renderer, RendererConfig, save_png};
use dpl_testbed::run::files::refuse_existing;
use dpl_testbed::scene::{CameraKind, panda_on_table, task_scene};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Task scene to render (picking, drawer, door), props at the centre of the placement
    /// square; without it, the Panda alone on its table.
    #[arg(long)]
    task: Option<String>,
    /// Camera to render from.
    #[arg(long, value_enum, default_value_t = CameraKind::Task)]
    camera: CameraKind,
    /// Image side in pixels (default 64 for the task camera, 256 for the bird's-eye view;
    /// at most 1024).
    #[arg(long)]
    size: Option<u32>,
    /// Arm joint positions, comma-separated (default: the ready pose).
    #[arg(long, value_name = "Q1,...", allow_hyphen_values = true)]
    q: Option<String>,
    /// Output PNG file.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
    /// Replace an existing file.
    #[arg(long)]
    force: bool,
}

/// Renders one frame.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    refuse_existing(&args.out, args.force)?;
    let q = match &args.q {
        Some(text) => {
            let v = super::robot::parse_q(text)?;
            let n = v.len();
            let Ok(q) = <[f64; 7]>::try_from(v) else {
                bail!("--q needs the 7 arm joint positions of the Panda, got {n}");
            };
            q
        }
        None => panda::READY,
    };
    let size = args.size.unwrap_or(args.camera.default_size());
    let task = args.task.as_deref().map(dpl_tasks::task).transpose()?;
    let camera = args.camera.camera_for(task.as_deref(), size);
    camera.validate()?;
    let world = match &task {
        Some(t) => task_scene(t.as_ref(), &q)?.world,
        None => panda_on_table(&q)?.0,
    };
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let frame = renderer.render(&world, &camera)?;
    save_png(&frame.to_image(), &args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "wrote {} ({}x{}, {} on {})",
        args.out.display(),
        frame.width(),
        frame.height(),
        renderer.adapter().name,
        renderer.adapter().backend
    );
    Ok(())
}
