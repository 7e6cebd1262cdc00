//! What the tests share: running the `groot` binary the way a user does, reading Rerun
//! recordings, an in-process Rerun gRPC server to stream to, and an inspector harness
//! without a renderer.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// The `groot` binary, ready for arguments.
pub fn groot_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_groot"))
}

/// Runs the `groot` binary with `args`.
pub fn groot(args: &[&str]) -> Output {
    groot_command()
        .args(args)
        .output()
        .expect("the groot binary runs")
}

/// What a command printed on standard output.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Its standard output, after checking that it succeeded (its standard error if not).
pub fn ok(out: Output) -> String {
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `command` and returns what [`ok`] does.
pub fn run_ok(command: &mut Command) -> String {
    ok(command.output().expect("the groot binary runs"))
}

/// A failing command's error: a non-zero exit and one line on standard error, `error: ...`.
pub fn one_line_error(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "expected failure, got: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "error is not one line: {err}");
    assert!(err.starts_with("error:"), "{err}");
    err
}

/// The bundled demo run.
pub fn demo_run() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/run")
}

/// The demo after two large optimiser steps on its own slice, in `dir/changed`: another
/// policy of the same shape, for comparing two runs.
pub fn changed_demo_run(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("changed");
    run_ok(
        groot_command()
            .args(["train", "--data"])
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/data"))
            .args(["--config", "cpu_third", "--init"])
            .arg(demo_run())
            .args(["--set", "train.lr=0.02", "--set", "train.warmup=1"])
            .args([
                "--set",
                "train.decay_steps=0",
                "--set",
                "train.val_episodes=0",
            ])
            .args(["--steps", "2", "--out"])
            .arg(&out),
    );
    out
}

/// A path as a command-line argument.
pub fn p(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

/// Per entity: the chunks' rows on the step timeline (static rows under -1), and the
/// scalar values logged, in step order.
#[derive(Default, Debug)]
pub struct Entity {
    pub steps: Vec<i64>,
    pub scalars: Vec<f64>,
    pub texts: Vec<String>,
}

pub fn read_rrd(path: &Path) -> BTreeMap<String, Entity> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut entities: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in DecoderApp::decode_lazy(file) {
        add(&mut entities, msg.unwrap());
    }
    entities
}

/// Adds what one message logs to `entities`.
fn add(entities: &mut BTreeMap<String, Entity>, msg: LogMsg) {
    let LogMsg::ArrowMsg(_, arrow) = msg else {
        return;
    };
    let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
    let name = chunk
        .entity_path()
        .to_string()
        .trim_start_matches('/')
        .to_string();
    if name.starts_with("__") {
        return;
    }
    let entity = entities.entry(name).or_default();
    let steps: Vec<i64> = match chunk.timelines().get(&"step".into()) {
        Some(column) => column.times_raw().to_vec(),
        None => vec![-1; chunk.num_rows()],
    };
    entity.steps.extend(&steps);
    for d in chunk.component_descriptors() {
        let id = d.component.as_str();
        if id.ends_with(":scalars") {
            for s in chunk.iter_slices::<f64>(d.component) {
                entity.scalars.extend_from_slice(s);
            }
        }
        if id.ends_with(":text") {
            for s in chunk.iter_slices::<String>(d.component) {
                entity.texts.extend(s.iter().map(|t| t.to_string()));
            }
        }
    }
}

/// A Rerun gRPC server on a free loopback port, in this process: what the `rerun` viewer
/// runs to receive streams. Keep the runtime and handle alive while it is used.
pub struct Viewer {
    pub addr: std::net::SocketAddr,
    received: re_log_channel::LogReceiver,
    _handle: re_grpc_server::MessageProxyHandle,
    _runtime: tokio::runtime::Runtime,
}

pub fn viewer() -> Viewer {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let (received, handle) = runtime.block_on(async {
        re_grpc_server::spawn_with_recv(
            addr,
            re_grpc_server::ServerOptions::default(),
            re_grpc_server::shutdown::never(),
        )
    });
    let start = std::time::Instant::now();
    while std::net::TcpStream::connect(addr).is_err() {
        assert!(start.elapsed().as_secs() < 10, "the server never listened");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Viewer {
        addr,
        received,
        _handle: handle,
        _runtime: runtime,
    }
}

impl Viewer {
    /// What has arrived, waiting until `enough` says it is all there (or 20 s pass).
    pub fn entities(
        &self,
        enough: impl Fn(&BTreeMap<String, Entity>) -> bool,
    ) -> BTreeMap<String, Entity> {
        let mut entities = BTreeMap::new();
        let start = std::time::Instant::now();
        while !enough(&entities) && start.elapsed().as_secs() < 20 {
            let Ok(msg) = self
                .received
                .recv_timeout(std::time::Duration::from_millis(200))
            else {
                continue;
            };
            if let Some(re_log_channel::DataSourceMessage::LogMsg(msg)) = msg.data() {
                add(&mut entities, msg.clone());
            }
        }
        entities
    }
}

/// An H.264 MP4 (64 x 64, made by openh264 and muxed by muxide) of frames shown at
/// `times` seconds: frame k is dark with a bright 16 x 16 square at column `square(k)`.
pub fn mp4(times: &[f64], fps: f64) -> Vec<u8> {
    use openh264::encoder::{Encoder, EncoderConfig, FrameRate, FrameType};
    use openh264::formats::{RgbSliceU8, YUVBuffer};
    let config = EncoderConfig::new()
        .skip_frames(false)
        .max_frame_rate(FrameRate::from_hz(fps as f32));
    let mut encoder =
        Encoder::with_api_config(openh264::OpenH264API::from_source(), config).unwrap();
    let mut muxer = muxide::api::MuxerBuilder::new(Vec::<u8>::new())
        .video(muxide::api::VideoCodec::H264, 64, 64, fps)
        .build()
        .unwrap();
    for (k, &t) in times.iter().enumerate() {
        let mut rgb = vec![20u8; 64 * 64 * 3];
        for y in 24..40 {
            for x in square(k)..square(k) + 16 {
                rgb[(y * 64 + x) * 3..(y * 64 + x) * 3 + 3].copy_from_slice(&[250, 250, 250]);
            }
        }
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (64, 64)));
        let bits = encoder.encode(&yuv).unwrap();
        let key = matches!(bits.frame_type(), FrameType::IDR | FrameType::I);
        muxer.write_video(t, &bits.to_vec(), key).unwrap();
    }
    muxer.finish_in_place().unwrap();
    muxer.into_writer()
}

pub fn square(k: usize) -> usize {
    (k * 4) % 48
}

/// An inspector that opened `paths`, in a harness without a renderer (interaction only),
/// once everything has loaded.
pub fn harness(
    paths: &[std::path::PathBuf],
) -> egui_kittest::Harness<'static, groot::inspector::Inspector> {
    use groot::inspector::{Inspector, headless};
    let inspector = Inspector::new(paths, None);
    let mut h = egui_kittest::Harness::builder()
        .with_size(headless::SIZE)
        .with_context_setup(groot::inspector::install_fonts)
        .build_ui_state(|ui, app: &mut Inspector| app.show(ui), inspector);
    headless::settle(&mut h).unwrap();
    h
}

/// The whole number that follows the first `marker` in `text` ("... after 31 steps ...").
pub fn number_after(text: &str, marker: &str) -> usize {
    let rest = text.split(marker).nth(1);
    let word = rest.and_then(|r| r.split(' ').next());
    let parsed = word.and_then(|w| w.parse().ok());
    parsed.unwrap_or_else(|| panic!("no number after {marker:?} in {text}"))
}
