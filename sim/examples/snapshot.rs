//! Renders a table with two boxes to `snapshot.png` (and prints the adapter).
use dpl_sim::render::{Camera, Renderer, RendererConfig, save_png};
use dpl_sim::scene::{BoxBuilder, TableBuilder};
use dpl_sim::{Material, Pattern, WorldBuilder};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut world = WorldBuilder::new().build()?;
    let table = TableBuilder::new().build(&mut world);
    world.visuals_mut().set_material(
        table.collider,
        Material::solid(0.55, 0.42, 0.3).with_pattern(Pattern::Checker { cell: 0.1, contrast: 0.25 }),
    );
    let (_, red) = BoxBuilder::cube(0.05, 0.1).position([0.45, 0.0, 0.025]).build(&mut world);
    world.visuals_mut().set_material(red, Material::solid(0.8, 0.05, 0.05));
    let (_, blue) = BoxBuilder::cube(0.1, 0.1).position([0.3, 0.2, 0.05]).build(&mut world);
    world.visuals_mut().set_material(blue, Material::solid(0.1, 0.2, 0.8));
    let mut renderer = Renderer::new(RendererConfig::default())?;
    println!("{:?}", renderer.adapter());
    let cam = Camera::new([1.2, 0.0, 0.6], [0.35, 0.0, 0.05], [0.0, 0.0, 1.0], 45.0, 256, 256);
    let frame = renderer.render(&world, &cam)?;
    save_png(&frame.to_image(), std::env::args().nth(1).unwrap_or("snapshot.png".into()))?;
    Ok(())
}
