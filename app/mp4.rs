//! Reference videos in MP4 (H.264): the box structure checked before it is parsed, the
//! video track demuxed with re_mp4 and decoded with openh264 (Cisco's decoder, built from
//! its bundled source), and frames sampled at a rate in display order.
//!
//! Every bound is checked before work starts, so a bad or huge file is an error at once,
//! never a hang: the boxes must nest within the file, at most [`MAX_SAMPLES`] samples, and
//! at most [`MAX_DECODED_PIXELS`] to decode in all.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use anyhow::{Context, bail, ensure};
use image::RgbImage;
use openh264::OpenH264API;
use openh264::decoder::{DecodedYUV, Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;
use re_mp4::{Mp4, StsdBoxContent, Track};

/// The most samples (frames) a video track may have: 20 minutes at 60 frames/s.
pub const MAX_SAMPLES: u64 = 72_000;
/// The most pixels decoding may produce in all (every frame is decoded, kept or not):
/// 2^31, about 1,000 frames of 1080p, 30 s of decoding on this project's 2-core machine.
pub const MAX_DECODED_PIXELS: u64 = 1 << 31;
/// The largest sample (one encoded frame), bytes.
const MAX_SAMPLE_BYTES: u64 = 64 << 20;
/// Boxes nest at most this deep.
const MAX_DEPTH: usize = 16;
/// Boxes that hold boxes (re_mp4 walks into these).
const CONTAINERS: [&[u8; 4]; 12] = [
    b"moov", b"trak", b"mdia", b"minf", b"stbl", b"dinf", b"udta", b"edts", b"mvex", b"moof",
    b"traf", b"mfra",
];

/// Decodes the H.264 track of the MP4 at `path`, passing `keep` the frame shown at each
/// multiple of 1 / `rate` seconds from the first, in order: at most `max_frames` of them.
pub fn images(
    path: &Path,
    rate: f64,
    max_frames: usize,
    keep: &mut dyn FnMut(&RgbImage) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let name = path.display();
    let file = File::open(path).with_context(|| format!("{name}: cannot open"))?;
    let len = file.metadata()?.len();
    let mut reader = BufReader::new(file);
    check_boxes(&mut reader, len).with_context(|| format!("{name}: not a readable MP4"))?;
    reader.seek(SeekFrom::Start(0))?;
    let parsed =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Mp4::read(&mut reader, len)));
    let mp4 = match parsed {
        Ok(Ok(mp4)) => mp4,
        Ok(Err(e)) => bail!("{name}: not a readable MP4: {e}"),
        Err(_) => bail!("{name}: not a readable MP4: its sample tables are inconsistent"),
    };
    let (track, avc1) = video_track(&mp4).with_context(|| format!("{name}"))?;
    let decoded = track.samples.len() as u64 * u64::from(avc1.width) * u64::from(avc1.height);
    ensure!(
        decoded <= MAX_DECODED_PIXELS,
        "{name}: {} frames of {}x{} are too long to decode (at most {MAX_DECODED_PIXELS} pixels in all); cut it shorter",
        track.samples.len(),
        avc1.width,
        avc1.height
    );
    let times = track.samples.iter().map(|s| s.composition_timestamp);
    let (first, last) = (times.clone().min().unwrap_or(0), times.max().unwrap_or(0));
    let seconds = (last - first) as f64 / track.timescale.max(1) as f64;
    ensure!(
        seconds * rate < max_frames as f64,
        "{name}: {seconds:.1} s long, more than the {max_frames} frames at {rate} frames/s a reference video may have; cut it shorter"
    );
    decode(&mut reader, len, track, avc1, rate, keep).with_context(|| format!("{name}"))
}

/// Walks the boxes within `len` bytes: every box at least its 8-byte header and within its
/// parent, containers at most [`MAX_DEPTH`] deep, a `moov` at the top, and at most
/// [`MAX_SAMPLES`] samples in any `stsz`.
fn check_boxes(reader: &mut (impl Read + Seek), len: u64) -> anyhow::Result<()> {
    let top = walk(reader, 0, len, 0)?;
    ensure!(top.contains(b"moov"), "no moov box (is it an MP4?)");
    Ok(())
}

/// The box types directly within `start..end`, checking each as [`check_boxes`] says.
fn walk(
    reader: &mut (impl Read + Seek),
    start: u64,
    end: u64,
    depth: usize,
) -> anyhow::Result<Vec<[u8; 4]>> {
    ensure!(depth <= MAX_DEPTH, "boxes nest deeper than {MAX_DEPTH}");
    let mut kinds = Vec::new();
    let mut at = start;
    while at + 8 <= end {
        reader.seek(SeekFrom::Start(at))?;
        let mut header = [0u8; 8];
        reader.read_exact(&mut header)?;
        let kind: [u8; 4] = header[4..].try_into().expect("4 bytes");
        let (size, body) = match u32::from_be_bytes(header[..4].try_into().expect("4 bytes")) {
            0 if depth == 0 => (end - at, 8),
            1 => {
                let mut large = [0u8; 8];
                reader.read_exact(&mut large)?;
                (u64::from_be_bytes(large), 16)
            }
            size => (u64::from(size), 8),
        };
        let kind_name = String::from_utf8_lossy(&kind).into_owned();
        ensure!(
            size >= body && at + size <= end,
            "box {kind_name} at byte {at} claims {size} bytes, beyond its container (truncated?)"
        );
        if CONTAINERS.contains(&&kind) {
            walk(reader, at + body, at + size, depth + 1)?;
        }
        if &kind == b"stsz" {
            check_sample_count(reader, at + body, size - body)?;
        }
        kinds.push(kind);
        at += size;
    }
    Ok(kinds)
}

/// `stsz`: version/flags, sample size, sample count.
fn check_sample_count(reader: &mut (impl Read + Seek), body: u64, len: u64) -> anyhow::Result<()> {
    ensure!(len >= 12, "stsz box too short");
    reader.seek(SeekFrom::Start(body + 4))?;
    let mut fields = [0u8; 8];
    reader.read_exact(&mut fields)?;
    let count = u64::from(u32::from_be_bytes(fields[4..].try_into().expect("4 bytes")));
    ensure!(
        count <= MAX_SAMPLES,
        "a track of {count} frames is longer than a reference video may be ({MAX_SAMPLES})"
    );
    Ok(())
}

/// The first H.264 video track, or why there is none.
fn video_track(mp4: &Mp4) -> anyhow::Result<(&Track, &re_mp4::Avc1Box)> {
    for track in mp4.tracks().values() {
        if let StsdBoxContent::Avc1(avc1) = &track.trak(mp4).mdia.minf.stbl.stsd.contents {
            ensure!(!track.samples.is_empty(), "its H.264 track has no frames");
            return Ok((track, avc1));
        }
    }
    let video = mp4
        .tracks()
        .values()
        .find(|t| &t.trak(mp4).mdia.hdlr.handler_type.value == b"vide");
    match video {
        Some(t) => bail!(
            "its video is {}, not H.264: only H.264 MP4s are read (convert it, e.g. ffmpeg -i in -c:v libx264 out.mp4)",
            t.codec_string(mp4)
                .unwrap_or_else(|| "in an unknown codec".into())
        ),
        None => bail!("it has no video track (an audio-only MP4?)"),
    }
}

/// Decodes every sample in decode order and keeps the frames shown at each 1 / `rate` s.
fn decode(
    reader: &mut (impl Read + Seek),
    len: u64,
    track: &Track,
    avc1: &re_mp4::Avc1Box,
    rate: f64,
    keep: &mut dyn FnMut(&RgbImage) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let length_size = usize::from(avc1.avcc.length_size_minus_one) + 1;
    let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
    let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), config)
        .context("cannot start the H.264 decoder")?;
    // Output comes in display order: the k-th frame is the k-th smallest presentation time.
    let mut shown: Vec<f64> = track
        .samples
        .iter()
        .map(|s| s.composition_timestamp as f64 / track.timescale.max(1) as f64)
        .collect();
    shown.sort_by(f64::total_cmp);
    let mut sampler = Sampler::new(rate, shown);
    let (mut sample, mut annexb, mut failed) = (Vec::new(), Vec::new(), 0usize);
    for s in &track.samples {
        ensure!(
            s.size <= MAX_SAMPLE_BYTES && s.offset.checked_add(s.size).is_some_and(|e| e <= len),
            "frame {} lies beyond the end of the file (truncated?)",
            s.id
        );
        reader.seek(SeekFrom::Start(s.offset))?;
        sample.resize(s.size as usize, 0);
        reader.read_exact(&mut sample)?;
        annexb.clear();
        if s.is_sync {
            let sets = avc1.avcc.sequence_parameter_sets.iter();
            for set in sets.chain(&avc1.avcc.picture_parameter_sets) {
                annexb.extend_from_slice(&START_CODE);
                annexb.extend_from_slice(&set.bytes);
            }
        }
        to_annexb(&sample, length_size, &mut annexb)?;
        match decoder.decode(&annexb) {
            Ok(Some(yuv)) => sampler.offer(&yuv, keep)?,
            Ok(None) => {}
            Err(_) => failed += 1,
        }
    }
    for yuv in decoder.flush_remaining().unwrap_or_default() {
        sampler.offer(&yuv, keep)?;
    }
    ensure!(
        sampler.kept > 0,
        "none of its {} frames decoded ({failed} failed): only 8-bit 4:2:0 progressive H.264 is read",
        track.samples.len()
    );
    Ok(())
}

/// The Annex-B start code before every NAL unit.
const START_CODE: [u8; 4] = [0, 0, 0, 1];

/// An MP4 sample (NAL units, each after its big-endian length of `length_size` bytes) as
/// Annex B (each after a start code), appended to `out`.
pub fn to_annexb(sample: &[u8], length_size: usize, out: &mut Vec<u8>) -> anyhow::Result<()> {
    let mut at = 0;
    while at < sample.len() {
        let header = sample
            .get(at..at + length_size)
            .context("a NAL unit's length is cut off")?;
        let n = header
            .iter()
            .fold(0usize, |a, &b| (a << 8) | usize::from(b));
        let nal = sample
            .get(at + length_size..at + length_size + n)
            .context("a NAL unit is cut off")?;
        out.extend_from_slice(&START_CODE);
        out.extend_from_slice(nal);
        at += length_size + n;
    }
    Ok(())
}

/// Picks, from frames arriving in display order, the one shown at each 1 / rate seconds.
struct Sampler {
    period: f64,
    shown: Vec<f64>,
    /// Frames decoded so far.
    frame: usize,
    /// The next sampling time, seconds.
    next: f64,
    kept: usize,
}

impl Sampler {
    fn new(rate: f64, shown: Vec<f64>) -> Self {
        let first = shown.first().copied().unwrap_or(0.0);
        Self {
            period: 1.0 / rate,
            shown,
            frame: 0,
            next: first,
            kept: 0,
        }
    }

    /// Keeps `yuv` once for every sampling time within the span it is shown (from its
    /// presentation time to the next frame's; the last frame, at its own time only).
    fn offer(
        &mut self,
        yuv: &DecodedYUV<'_>,
        keep: &mut dyn FnMut(&RgbImage) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        const EPS: f64 = 1e-9;
        let at = self.shown.get(self.frame).copied().unwrap_or(f64::INFINITY);
        let until = self.shown.get(self.frame + 1).copied().unwrap_or(at + EPS);
        self.frame += 1;
        let mut copies = 0;
        while self.next < until - EPS {
            copies += usize::from(at <= self.next + EPS);
            self.next += self.period;
        }
        if copies == 0 {
            return Ok(());
        }
        let (w, h) = yuv.dimensions();
        let mut rgb = vec![0u8; w * h * 3];
        yuv.write_rgb8(&mut rgb);
        let image = RgbImage::from_raw(w as u32, h as u32, rgb).expect("w * h * 3 bytes");
        for _ in 0..copies {
            keep(&image)?;
            self.kept += 1;
        }
        Ok(())
    }
}
