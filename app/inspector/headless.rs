//! The inspector without a window: egui_kittest drives it and renders through offscreen
//! wgpu (Mesa's lavapipe on machines without a GPU). `groot screenshot` and the snapshot
//! tests share this, so the committed screenshots are what the tests compare against.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use egui_kittest::Harness;

use super::{Inspector, Tab};

/// Window size of the screenshots, points.
pub const SIZE: [f32; 2] = [1440.0, 900.0];
/// Longest wait for loading and computing before giving up.
const PATIENCE: Duration = Duration::from_secs(300);

/// A harness around an inspector that opened `paths`, with the wgpu renderer.
pub fn harness(paths: &[PathBuf]) -> Harness<'static, Inspector> {
    let inspector = Inspector::new(paths, None);
    Harness::builder()
        .with_size(SIZE)
        .with_pixels_per_point(1.0)
        .with_context_setup(super::install_fonts)
        .wgpu()
        .build_ui_state(|ui, app: &mut Inspector| app.show(ui), inspector)
}

/// Steps frames until nothing loads or computes, then a few more so that layout settles.
pub fn settle(harness: &mut Harness<'_, Inspector>) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        harness.step();
        if !harness.state().busy() {
            break;
        }
        anyhow::ensure!(
            start.elapsed() < PATIENCE,
            "the inspector was still busy after {} s",
            PATIENCE.as_secs()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for _ in 0..4 {
        harness.step();
    }
    Ok(())
}

/// Shows `tab` in the state its screenshot documents: the rollout instructed by an oracle
/// demonstration (its reference beside the frame), steered halfway to a typed sentence at
/// step 20 and shown at step 40; the dataset browser 20 frames into its first episode; the
/// explorer with video and text joined and the pointer on the first video (its clip in the
/// tooltip), which is selected; on an Atari run, the return panel 40 steps into a rollout
/// told its default target.
pub fn stage(harness: &mut Harness<'_, Inspector>, tab: Tab) -> anyhow::Result<()> {
    if tab == Tab::Rollout {
        steered_rollout(harness)?;
    }
    let app = harness.state_mut();
    app.tab = tab;
    match tab {
        Tab::Rollout => app.rollout.seek(40),
        Tab::Browser => app.browser.cursor = 20,
        Tab::Explorer => {
            app.explorer.join = true;
            app.explorer.select(0);
        }
        Tab::Spectrum => {}
        Tab::Returns => {
            if cfg!(feature = "atari") && app.shared.atari_checkpoint().is_some() {
                app.returns.play();
                settle(harness)?;
                harness.state_mut().returns.seek(40);
            }
        }
    }
    settle(harness)?;
    if tab == Tab::Explorer && harness.state().explorer.embedding().is_some() {
        hover_marker(harness, 0)?;
    } else {
        // Off every widget: where the explorer's marker lies depends on the t-SNE map, so
        // the other panels must not inherit that position (or its hover effects).
        harness.hover_at(egui::pos2(SIZE[0] - 4.0, SIZE[1] - 4.0));
        for _ in 0..4 {
            harness.step();
        }
    }
    let errors = harness.state().errors().to_vec();
    anyhow::ensure!(
        errors.is_empty(),
        "the inspector shows errors: {}",
        errors.join("; ")
    );
    Ok(())
}

/// The rollout of [`stage`]'s screenshot, up to its steer at step 20.
fn steered_rollout(harness: &mut Harness<'_, Inspector>) -> anyhow::Result<()> {
    let rollout = &mut harness.state_mut().rollout;
    rollout.source = super::rollout::Source::Demonstration;
    rollout.reset();
    settle(harness)?;
    harness.state_mut().rollout.seek(20);
    settle(harness)?;
    let rollout = &mut harness.state_mut().rollout;
    rollout.alpha = 0.5;
    rollout.steer(false);
    settle(harness)
}

/// Moves the pointer onto the explorer's marker `i`.
pub fn hover_marker(harness: &mut Harness<'_, Inspector>, i: usize) -> anyhow::Result<()> {
    let at = harness
        .state()
        .explorer
        .marker_on_screen(i)
        .ok_or_else(|| anyhow::anyhow!("the explorer has no marker {i}"))?;
    harness.hover_at(at);
    // Past egui's tooltip delay (the harness advances 1/60 s a step).
    for _ in 0..45 {
        harness.step();
    }
    Ok(())
}

/// Renders every panel on `paths`, in tab order.
pub fn render_all(paths: &[PathBuf]) -> anyhow::Result<Vec<(Tab, image::RgbaImage)>> {
    let mut harness = harness(paths);
    settle(&mut harness)?;
    Tab::ALL
        .iter()
        .map(|&tab| {
            stage(&mut harness, tab)?;
            let image = harness
                .render()
                .map_err(|e| anyhow::anyhow!("rendering the {} panel: {e}", tab.slug()))?;
            Ok((tab, image))
        })
        .collect()
}
