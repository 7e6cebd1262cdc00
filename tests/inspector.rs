//! The inspector driven headlessly through egui_kittest: every panel rendered with wgpu
//! (lavapipe on machines without a GPU) and compared with the committed screenshots, and
//! what the mouse and keyboard do.

use std::path::{Path, PathBuf};

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions, try_image_snapshot_options};
use groot::inspector::{Inspector, Tab, demo_paths, headless};

mod common;
use common::harness;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A file dropped on the window, as winit reports it.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_file(h: &mut Harness<'_, Inspector>, path: PathBuf) {
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(path)));
}

/// Pixels each panel may differ by from its committed screenshot. The explorer's t-SNE map
/// and the spectrum's points are model outputs, whose last bits differ between CPUs (burn's
/// matmul kernels for AVX2 and for AVX-512 sum in different orders): t-SNE amplifies that
/// into a different map (141,167 of 1,296,000 pixels on an AMD EPYC against screenshots
/// from another machine), and the spectrum's near-zero KL axis into moved points (6,717).
/// Chrome, text and layout must still match; a panel that fails to draw differs by far more.
fn tolerance(tab: Tab) -> usize {
    match tab {
        Tab::Explorer => 250_000,
        Tab::Spectrum => 20_000,
        Tab::Rollout | Tab::Browser | Tab::Returns => 400,
    }
}

#[test]
fn every_panel_matches_its_committed_screenshot() {
    let mut failures = Vec::new();
    for (tab, image) in headless::render_all(&demo_paths()).unwrap() {
        let options = SnapshotOptions::new()
            .output_path(root().join("screenshots"))
            .threshold(1.0)
            .max_failed_pixels(tolerance(tab));
        if let Err(e) = try_image_snapshot_options(&image, tab.slug(), &options) {
            failures.push(format!("{}: {e}", tab.slug()));
        }
    }
    assert!(
        failures.is_empty(),
        "{}\n(re-render with `groot screenshot` if the change is intended)",
        failures.join("\n")
    );
}

#[test]
fn a_gif_beyond_the_decoder_limits_dropped_on_the_window_is_an_error_in_it() {
    let mut h = harness(&demo_paths());
    let dir = tempfile::tempdir().unwrap();
    let bomb = dir.path().join("bomb.gif");
    // 35 bytes: a 65535 x 65535 screen holding one 1x1 frame.
    let mut gif = b"GIF89a\xff\xff\xff\xff\x80\x00\x00\x00\x00\x00\xff\xff\xff".to_vec();
    gif.extend([0x2c, 0, 0, 0, 0, 1, 0, 1, 0, 0, 2, 2, 0x44, 0x01, 0, 0x3b]);
    std::fs::write(&bomb, &gif).unwrap();
    drop_file(&mut h, bomb);
    h.step();
    headless::settle(&mut h).unwrap();
    let errors = h.state().errors().to_vec();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("bomb.gif") && errors[0].contains("4096"),
        "{errors:?}"
    );
    h.get_by_label(&errors[0]);
}

#[test]
fn a_bad_file_dropped_on_the_window_shows_an_error_and_the_app_keeps_running() {
    let mut h = harness(&demo_paths());
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("notes.txt");
    std::fs::write(&bad, "not a video").unwrap();
    drop_file(&mut h, bad.clone());
    h.step();
    let errors = h.state().errors().to_vec();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].contains("notes.txt"), "{errors:?}");
    h.get_by_label(&errors[0]);

    // Still working: a dataset episode dropped next becomes the rollout's instruction.
    let episode = PathBuf::from(format!("{}#4", demo_paths()[1].display()));
    drop_file(&mut h, episode);
    h.step();
    headless::settle(&mut h).unwrap();
    assert_eq!(h.state().errors().len(), 1);
    let record = h
        .state()
        .rollout
        .record()
        .expect("a rollout under the dropped video");
    assert!(
        record.header.instruction.starts_with("video: data#4"),
        "{}",
        record.header.instruction
    );
}

#[test]
fn space_plays_and_arrows_step_the_rollout() {
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Rollout;
    h.step();
    h.key_press(egui::Key::ArrowRight);
    h.step();
    h.key_press(egui::Key::ArrowRight);
    h.step();
    headless::settle(&mut h).unwrap();
    assert_eq!(h.state().rollout.cursor, 2);
    assert_eq!(
        h.state().rollout.record().unwrap().steps.len(),
        2,
        "steps only as far as asked"
    );
    h.key_press(egui::Key::ArrowLeft);
    h.step();
    assert_eq!(h.state().rollout.cursor, 1);
    h.key_press(egui::Key::Space);
    h.step();
    assert!(h.state().rollout.playing);
    h.get_by_label("‖ pause").click();
    h.step();
    assert!(!h.state().rollout.playing);
}

#[test]
fn without_a_checkpoint_the_oracle_acts_in_the_rollout_panel() {
    let mut h = harness(&[]);
    h.state_mut().tab = Tab::Rollout;
    h.step();
    h.get_by_label("▶|").click();
    h.step();
    headless::settle(&mut h).unwrap();
    let record = h.state().rollout.record().expect("an oracle rollout");
    assert_eq!(record.header.policy, "oracle");
    assert_eq!(record.steps.len(), 1);
}

#[test]
fn a_typed_sentence_is_embedded_and_marked_on_the_map() {
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Explorer;
    h.step();
    let points = h
        .state()
        .explorer
        .embedding()
        .expect("the map")
        .points
        .len();
    assert_eq!(points, 600, "the demo's 300 videos and their 300 texts");
    h.get_by_label("Embed sentence").click();
    h.step();
    headless::settle(&mut h).unwrap();
    let probes = h.state().explorer.probes();
    assert_eq!(probes.len(), 1);
    assert!(probes[0].name.starts_with("text: "));
}

#[test]
fn every_open_checkpoint_gets_a_spectrum_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let copy = exported_demo(dir.path(), "copy");
    let mut paths = demo_paths();
    paths.push(paths[0].clone());
    paths.push(copy);
    let mut h = harness(&paths);
    h.state_mut().tab = Tab::Spectrum;
    h.step();
    let scores = h.state().spectrum.scores();
    assert_eq!(h.state().shared.checkpoints.len(), 3);
    assert_eq!(scores.len(), 2, "the same run opened twice is scored once");
    for s in scores {
        assert_eq!(
            s.points.len(),
            200,
            "the first segments of the first 200 episodes"
        );
        assert!(s.points.iter().all(|p| p.r > 0.0 && p.r <= 1.0));
    }
    // The copy holds the same weights, so the same numbers.
    assert_eq!(scores[0].points, scores[1].points);
    let state = std::fs::read_to_string(demo_paths()[0].join("checkpoint/state.json")).unwrap();
    let step = serde_json::from_str::<serde_json::Value>(&state).unwrap()["step"].clone();
    assert!(
        h.query_all_by_label(&format!("copy @ {step}")).count() >= 2,
        "a column and a curve for the copy"
    );
}

#[test]
fn file_open_loads_a_typed_path() {
    let mut h = harness(&[]);
    h.get_by_label("File").click();
    h.run_steps(3);
    h.get_by_label("Open…").click();
    h.run_steps(3);
    let here = std::env::current_dir().unwrap().display().to_string();
    let path_field = |n: &egui_kittest::kittest::AccessKitNode<'_>| {
        n.role() == egui::accesskit::Role::TextInput && n.value().as_deref() == Some(here.as_str())
    };
    h.get_by(path_field).click();
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.step();
    h.get_by(path_field)
        .type_text(&demo_paths()[1].display().to_string());
    h.run_steps(3);
    h.get_by_label("a dataset");
    h.get_by_role_and_label(egui::accesskit::Role::Button, "Open")
        .click();
    h.step();
    headless::settle(&mut h).unwrap();
    let data = h.state().shared.data.as_ref().expect("the dataset opened");
    assert_eq!(data.len(), 300);
}

#[test]
fn hovering_a_marker_and_using_its_clip_instructs_the_rollout() {
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Explorer;
    h.step();
    headless::hover_marker(&mut h, 3).unwrap();
    assert_eq!(h.state().explorer.hovered(), Some(3));
    h.get_by_label("episode 3 (video)");
    let at = h.state().explorer.marker_on_screen(3).unwrap();
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: Default::default(),
    });
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: Default::default(),
    });
    h.step();
    h.step();
    h.get_by_label("Use the clip as the rollout's instruction")
        .click();
    h.step();
    headless::settle(&mut h).unwrap();
    let record = h.state().rollout.record().unwrap();
    assert!(
        record
            .header
            .instruction
            .starts_with("video: episode 3 (first segment)"),
        "{}",
        record.header.instruction
    );
}

#[test]
fn a_dataset_segment_becomes_the_rollout_instruction() {
    let data = groot_core::data::Dataset::open(&demo_paths()[1]).unwrap();
    let record = &data.manifest().episodes[2];
    let segment = groot_core::run::Run::open(&demo_paths()[0])
        .unwrap()
        .config
        .train
        .segment;
    let expected = format!("video: episode 2 [0, {})", record.length.min(segment));
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Browser;
    h.step();
    h.get_by_label_contains(&record.instruction).click();
    h.step();
    headless::settle(&mut h).unwrap();
    assert_eq!(h.state().browser.selected, Some(2));
    h.get_by_label("Use this segment as the rollout's instruction")
        .click();
    h.step();
    headless::settle(&mut h).unwrap();
    let record = h.state().rollout.record().unwrap();
    assert!(
        record.header.instruction.starts_with(&expected),
        "{}",
        record.header.instruction
    );
}

#[test]
fn export_to_rerun_writes_the_rollout() {
    let mut h = harness(&demo_paths());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("from-window.rrd");
    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.seek(5);
    h.state_mut().rollout.export_path = out.display().to_string();
    headless::settle(&mut h).unwrap();
    h.get_by_label("Export to Rerun").click();
    h.step();
    headless::settle(&mut h).unwrap();
    assert!(std::fs::metadata(&out).unwrap().len() > 1000);
    h.get_by_label(&format!("wrote {}", out.display()));
}

#[test]
fn export_gif_writes_every_step_of_the_rollout() {
    let mut h = harness(&demo_paths());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("from-window.gif");
    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.seek(5);
    h.state_mut().rollout.export_path = dir.path().join("from-window.rrd").display().to_string();
    headless::settle(&mut h).unwrap();
    h.get_by_label("Export GIF").click();
    h.step();
    headless::settle(&mut h).unwrap();
    h.get_by_label(&format!("wrote {}", out.display()));
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&out).unwrap(),
    ))
    .unwrap();
    let frames = image::AnimationDecoder::into_frames(gif).count();
    let steps = h.state().rollout.record().expect("a rollout").steps.len();
    assert_eq!(frames, steps + 1, "one frame per observation");
}

#[test]
fn save_map_writes_the_map_as_png_and_its_points_as_csv() {
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Explorer;
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("map");
    h.state_mut().explorer.export_stem = stem.display().to_string();
    h.step();
    h.get_by_label("Save map (PNG + CSV)").click();
    h.step();
    headless::settle(&mut h).unwrap();
    let e = h.state().explorer.embedding().expect("the map");
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows[0], "episode,kind,family,block,labeled,x,y,instruction");
    assert_eq!(rows.len(), e.points.len() + 1);
    let first: Vec<&str> = rows[1].splitn(8, ',').collect();
    assert_eq!(first[0], e.points[0].episode.to_string());
    assert_eq!(first[1], "video");
    assert_eq!(first[5].parse::<f32>().unwrap(), e.xy[0][0]);
    assert_eq!(first[7], format!("\"{}\"", e.points[0].instruction));
    let png = image::open(stem.with_extension("png")).unwrap().to_rgb8();
    let side = groot::inspector::latent_map::PNG_SIDE;
    assert_eq!(png.dimensions(), (side, side));
    let [x, y] = groot::inspector::latent_map::png_position(e, e.xy[0]);
    assert_ne!(
        png.get_pixel(x, y).0,
        [12, 12, 12],
        "a video's disc is drawn where it lies"
    );
    assert_eq!(png.get_pixel(0, 0).0, [12, 12, 12], "the margin is empty");
}

#[test]
fn steering_from_the_window_changes_z_mid_rollout_and_marks_it_on_the_map() {
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Explorer;
    h.step();
    headless::settle(&mut h).unwrap();
    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.seek(6);
    headless::settle(&mut h).unwrap();
    h.state_mut().rollout.alpha = 1.0;
    h.step();
    h.get_by_label("Steer from step 6").click();
    h.step();
    headless::settle(&mut h).unwrap();
    let text = h.state().rollout.steer_text.clone();
    let record = h.state().rollout.record().expect("a rollout");
    assert_eq!(record.steers.len(), 1);
    assert_eq!(record.steers[0].from, 6);
    assert!(
        record.steers[0]
            .said
            .ends_with(&format!("100% text: {text}"))
    );
    let mark = h
        .state()
        .explorer
        .rollout_mark()
        .expect("the steered z is marked");
    assert!(mark.name.contains(&text));
    // The panel keeps stepping from the steer with the new z, and a sample differs from it.
    h.state_mut().rollout.seek(9);
    headless::settle(&mut h).unwrap();
    assert!(h.state().rollout.record().unwrap().steps.len() >= 9);
    h.get_by_label("Sample z").click();
    h.step();
    headless::settle(&mut h).unwrap();
    let record = h.state().rollout.record().unwrap();
    assert_eq!(record.steers.len(), 2);
    assert!(record.steers[1].said.starts_with("a sample of "));
    assert_ne!(record.steers[1].z, record.steers[0].z);
}

#[test]
fn stream_to_rerun_sends_each_step_to_a_running_viewer_and_an_absent_one_is_an_error() {
    let viewer = common::viewer();
    let mut h = harness(&demo_paths());
    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.seek(3);
    headless::settle(&mut h).unwrap();
    h.state_mut().rollout.stream_addr = viewer.addr.to_string();
    h.get_by_label("Stream to Rerun").click();
    h.step();
    headless::settle(&mut h).unwrap();
    assert!(h.state().rollout.streaming(), "connected");
    // What was there before streaming began arrives, and so does every step after.
    h.state_mut().rollout.seek(8);
    headless::settle(&mut h).unwrap();
    let got = viewer.entities(|e| e.get("distance").is_some_and(|d| d.steps.contains(&7)));
    for t in 0..=8 {
        assert!(
            got["observation"].steps.contains(&t),
            "observation {t}: {:?}",
            got["observation"].steps
        );
    }
    assert!(got["instruction"].texts[0].contains("policy: agent"));
    // Nothing listens on this port: a message in the window, and the rollout goes on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    h.get_by_label("Stream to Rerun").click();
    h.step();
    h.state_mut().rollout.stream_addr = format!("127.0.0.1:{port}");
    h.step();
    h.get_by_label("Stream to Rerun").click();
    h.step();
    headless::settle(&mut h).unwrap();
    assert!(!h.state().rollout.streaming());
    h.get_by_label(&format!(
        "Stream to Rerun: no Rerun viewer at 127.0.0.1:{port} (start one with `rerun`, or give another address): Connection refused (os error 111)"
    ));
    h.state_mut().rollout.seek(10);
    headless::settle(&mut h).unwrap();
    assert!(h.state().rollout.record().unwrap().steps.len() >= 10);
}

#[test]
fn an_mp4_dropped_on_the_window_becomes_the_rollouts_instruction() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("reference.mp4");
    let times: Vec<f64> = (0..20).map(|k| k as f64 / 20.0).collect();
    std::fs::write(&path, common::mp4(&times, 20.0)).unwrap();
    let mut h = harness(&demo_paths());
    drop_file(&mut h, path);
    h.step();
    headless::settle(&mut h).unwrap();
    let video = h
        .state()
        .rollout
        .video
        .as_ref()
        .expect("the MP4 is the instruction");
    assert_eq!(
        (video.name.as_str(), video.frames.len()),
        ("reference.mp4", 10)
    );
    let record = h.state().rollout.record().expect("a rollout");
    assert_eq!(
        record.header.instruction,
        "video: reference.mp4 (10 frames)"
    );
    assert_eq!(record.header.reference.as_ref().unwrap().frames.len(), 10);
}

/// `groot export` of the demo run into `dir/name`: the same weights under another name.
fn exported_demo(dir: &Path, name: &str) -> PathBuf {
    let copy = dir.join(name);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_groot"))
        .arg("export")
        .arg(&demo_paths()[0])
        .arg("--out")
        .arg(&copy)
        .status()
        .unwrap();
    assert!(status.success());
    copy
}

/// The demo and an export of it named `demo-copy` (the same weights), opened with the demo's
/// slice, the demo first: it acts, the copy is there to compare with.
fn demo_and_its_copy(dir: &Path) -> (Vec<PathBuf>, PathBuf) {
    let copy = exported_demo(dir, "demo-copy");
    let demo = demo_paths();
    (vec![demo[0].clone(), copy.clone(), demo[1].clone()], copy)
}

fn snapshot(h: &mut Harness<'_, Inspector>, name: &str, tolerance: usize) {
    h.hover_at(egui::pos2(headless::SIZE[0] - 4.0, headless::SIZE[1] - 4.0));
    for _ in 0..4 {
        h.step();
    }
    let image = h.render().unwrap();
    let options = SnapshotOptions::new()
        .output_path(root().join("screenshots"))
        .threshold(1.0)
        .max_failed_pixels(tolerance);
    try_image_snapshot_options(&image, name, &options)
        .unwrap_or_else(|e| panic!("{name}: {e} (re-render with UPDATE_SNAPSHOTS=1 if intended)"));
}

#[test]
fn the_ab_rollout_and_the_two_map_explorer_match_their_committed_screenshots() {
    let dir = tempfile::tempdir().unwrap();
    let (paths, copy) = demo_and_its_copy(dir.path());
    let mut h = headless::harness(&paths);
    headless::settle(&mut h).unwrap();
    assert_eq!(
        h.state().shared.checkpoint().unwrap().dir,
        paths[0],
        "the run given first acts, whichever load finished last"
    );
    let names: Vec<String> = h
        .state()
        .shared
        .checkpoints
        .iter()
        .map(|c| c.name())
        .collect();
    assert_eq!(
        names,
        vec!["demo", "demo-copy"],
        "listed in the order given"
    );
    let other = h.state().shared.checkpoints[1].clone();
    assert_eq!(other.dir, copy);

    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.compare_with(Some(other.clone()));
    headless::settle(&mut h).unwrap();
    h.state_mut().rollout.seek(30);
    headless::settle(&mut h).unwrap();
    let rollout = &h.state().rollout;
    let (a, b) = (
        rollout.record().unwrap(),
        rollout.counterpart().unwrap().record().unwrap(),
    );
    assert!(a.frames.len() > 1);
    assert_eq!(a.frames, b.frames, "the same weights see the same episode");
    assert_eq!(rollout.divergence(), None);
    h.get_by_label("Their actions agree within a bin so far.");
    snapshot(&mut h, "rollout-ab", 400);

    h.state_mut().tab = Tab::Explorer;
    h.state_mut().explorer.compare_with(Some(other));
    headless::settle(&mut h).unwrap();
    let explorer = &h.state().explorer;
    let (a, b) = (
        explorer.embedding().unwrap(),
        explorer.other_embedding().unwrap(),
    );
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(
            (p.episode, p.video, &p.mu),
            (q.episode, q.video, &q.mu),
            "the same latents"
        );
    }
    assert_eq!(a.retrieval, b.retrieval);
    snapshot(&mut h, "explorer-compare", 250_000);
}

#[test]
fn an_ab_rollout_of_two_different_runs_marks_where_they_part() {
    let dir = tempfile::tempdir().unwrap();
    let changed = common::changed_demo_run(dir.path());
    let paths = vec![demo_paths()[0].clone(), changed, demo_paths()[1].clone()];
    let mut h = harness(&paths);
    let other = h.state().shared.checkpoints[1].clone();
    h.state_mut().tab = Tab::Rollout;
    h.state_mut().rollout.compare_with(Some(other));
    headless::settle(&mut h).unwrap();
    h.state_mut().rollout.seek(200);
    headless::settle(&mut h).unwrap();
    let rollout = &h.state().rollout;
    let d = rollout.divergence().expect("the two policies part");
    let (a, b) = (
        rollout.record().unwrap(),
        rollout.counterpart().unwrap().record().unwrap(),
    );
    assert_eq!(a.frames[0], b.frames[0], "one layout");
    assert_eq!(Some(d), groot::compare::first_divergence(a, b));
    h.step();
    h.get_by_label(&format!("go to step {d}")).click();
    h.step();
    assert_eq!(h.state().rollout.cursor, d);
}
