//! Reads recordings back (MCAP with the `mcap` crate, RRD with Rerun's own
//! decoder): the run description, the recorded cloth positions per step, and
//! the per-step metrics.

use super::mcap_sink::{METRICS_TOPIC, RUN_METADATA, SUMMARY_METADATA};
use super::rerun_sink::{CLOTH_ENTITY, DESCRIPTION_ENTITY, DESCRIPTION_MARKER};
use super::{RecordError, RunDescription};
use std::collections::BTreeMap;
use std::path::Path;

/// One recorded step of the cloth.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedStep {
    pub step: u64,
    /// f32 positions, m.
    pub positions: Vec<[f32; 3]>,
}

/// Depth and normal maps as a recording holds them (the first set logged).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMaps {
    /// Side, pixels.
    pub resolution: u32,
    pub front_depth: Vec<f32>,
    pub back_depth: Vec<f32>,
    pub front_normal: Vec<[u8; 4]>,
    pub back_normal: Vec<[u8; 4]>,
    /// A moving body's surface velocity, m/s; empty where none was recorded.
    pub front_velocity: Vec<[f32; 3]>,
    pub back_velocity: Vec<[f32; 3]>,
}

/// A recording read back.
#[derive(Debug, Clone)]
pub struct Recording {
    pub format: &'static str,
    pub description: RunDescription,
    /// Recorded cloth positions, ordered by step (step 0 = initial state).
    pub steps: Vec<RecordedStep>,
    /// Per-step metrics as logged (MCAP: the `/metrics` JSON; RRD: the scalars).
    pub metrics: Vec<BTreeMap<String, f64>>,
    /// Message count per topic / entity.
    pub streams: BTreeMap<String, usize>,
    /// The run summary, when the run reached its end (also after a blow-up).
    pub summary: Option<serde_json::Value>,
    /// The first depth and normal maps logged (MCAP only; None for RRD or
    /// runs without image collision).
    pub maps: Option<RecordedMaps>,
    /// The names of the views of the viewer layout (blueprint) the file
    /// carries (RRD; empty for MCAP, whose viewer lays out itself).
    pub blueprint_views: Vec<String>,
    /// Each view's contents: its query expressions by view name (views
    /// that give none show everything under their origin).
    pub blueprint_contents: BTreeMap<String, Vec<String>>,
}

pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::Read { path: path.display().to_string(), message: e.to_string() })?;
    read_bytes(path, &bytes)
}

/// A recording from its bytes (`path` names it in messages): MCAP or RRD by
/// the magic at the start. Any bytes give a recording or an error, never a
/// panic (fuzzed: fuzz/ and tests/fuzz_corpus.rs).
pub fn read_bytes(path: &Path, bytes: &[u8]) -> Result<Recording, RecordError> {
    if bytes.starts_with(mcap::MAGIC) {
        check_mcap_chunks(bytes).map_err(|m| RecordError::format(path, m))?;
        read_mcap(path, bytes)
    } else if bytes.starts_with(b"RRF2") || bytes.starts_with(b"RRF") {
        check_rrd_frames(bytes).map_err(|m| RecordError::format(path, m))?;
        // The Rerun decoder (through arrow) panics on some corrupt files:
        // contained here, quietly, and reported as what it is.
        quietly(|| read_rrd(path, bytes)).unwrap_or_else(|m| Err(RecordError::format(path, format!("the Rerun decoder failed on this file: {m}"))))
    } else {
        Err(RecordError::format(path, "expected an MCAP (.mcap) or Rerun (.rrd) file"))
    }
}

/// Walks an MCAP file's top-level records and refuses a chunk whose stated
/// uncompressed size could not come from its compressed bytes: the `mcap`
/// crate allocates that size before decompressing (a corrupt 8-byte field
/// asked for 7.8e18 bytes and aborted the process).
fn check_mcap_chunks(bytes: &[u8]) -> Result<(), String> {
    const CHUNK: u8 = 0x06;
    // zstd and lz4 stay far under this ratio on real data; plain chunks are 1:1.
    const MAX_RATIO: u64 = 1 << 12;
    let u64_at = |o: usize| bytes.get(o..o + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap()));
    let mut at = mcap::MAGIC.len();
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let Some(len) = u64_at(at + 1) else { break };
        let body = at + 9;
        if op == CHUNK {
            // start time, end time, uncompressed size, crc, compression (u32 length + text), records (u64 length + bytes)
            let (Some(uncompressed), Some(compression_len)) = (u64_at(body + 16), bytes.get(body + 28..body + 32)) else { break };
            let compression_len = u32::from_le_bytes(compression_len.try_into().unwrap()) as usize;
            let Some(records) = u64_at(body + 32 + compression_len) else { break };
            let room = len.saturating_sub(40 + compression_len as u64);
            if records > room {
                return Err(format!("the chunk at byte {at} says it holds {records} compressed bytes but has room for {room}: corrupt"));
            }
            if uncompressed > records.saturating_mul(MAX_RATIO).saturating_add(1 << 20) || uncompressed > 1 << 34 {
                return Err(format!("the chunk at byte {at} says it holds {uncompressed} bytes uncompressed from {records} compressed: corrupt"));
            }
            // The records inside: each length must fit what is left (the mcap
            // crate reserves a record's stated length before reading it).
            let start = body + 40 + compression_len;
            let (Some(compression), Some(raw)) = (bytes.get(body + 32..body + 32 + compression_len), bytes.get(start..start.saturating_add(records as usize)))
            else {
                return Err(format!("the chunk at byte {at} runs past the end of the file"));
            };
            let inner = match compression {
                b"" => std::borrow::Cow::Borrowed(raw),
                b"zstd" => std::borrow::Cow::Owned(
                    zstd::bulk::decompress(raw, uncompressed as usize).map_err(|e| format!("the chunk at byte {at} does not decompress: {e}"))?,
                ),
                // Other compressions: only the sizes above are checked.
                _ => std::borrow::Cow::Borrowed(&[][..]),
            };
            let mut k = 0usize;
            while k + 9 <= inner.len() {
                let n = u64::from_le_bytes(inner[k + 1..k + 9].try_into().unwrap());
                if n > (inner.len() - k - 9) as u64 {
                    return Err(format!("a record in the chunk at byte {at} says it is {n} bytes long with {} left: corrupt", inner.len() - k - 9));
                }
                k += 9 + n as usize;
            }
        }
        if op != CHUNK && len > (bytes.len() - body) as u64 {
            return Err(format!("the record at byte {at} says it is {len} bytes long with {} left: corrupt", bytes.len() - body));
        }
        match usize::try_from(len).ok().and_then(|l| body.checked_add(l)) {
            Some(next) if next > at => at = next,
            _ => break,
        }
    }
    Ok(())
}

/// Walks an RRD stream's frames (a 12-byte stream header, then frames of a
/// u64 kind, a u64 length and the payload) and refuses a frame longer than
/// what is left: the Rerun decoder allocates the stated length first (a
/// corrupt length asked for 9.9 TB and aborted the process under the fuzzer).
fn check_rrd_frames(bytes: &[u8]) -> Result<(), String> {
    const STREAM_HEADER: usize = 12;
    let u64_at = |o: usize| bytes.get(o..o + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap()));
    let mut at = 0usize;
    while at < bytes.len() {
        if bytes[at..].starts_with(b"RRF") {
            // A (concatenated) stream's header.
            at += STREAM_HEADER;
            continue;
        }
        let (Some(kind), Some(len)) = (u64_at(at), u64_at(at + 8)) else { break };
        let left = (bytes.len() - (at + 16).min(bytes.len())) as u64;
        if len > left {
            return Err(format!("the frame at byte {at} (kind {kind}) says it is {len} bytes long with {left} left: corrupt"));
        }
        if kind == 0 {
            // End of a stream: a footer or another stream may follow; the decoder checks those.
            break;
        }
        if kind == ARROW_MSG {
            check_arrow_msg(&bytes[at + 16..at + 16 + len as usize]).map_err(|e| format!("the Arrow message at byte {at}: {e}"))?;
        }
        at += 16 + len as usize;
    }
    Ok(())
}

/// RRD frame kind of an Arrow message (re_log_encoding's MessageKind).
const ARROW_MSG: u64 = 2;

/// The fields of rerun's `ArrowMsg` protobuf whose sizes the decoder trusts
/// (tags as in re_protos; the others are skipped).
#[derive(Clone, PartialEq, prost::Message)]
struct ArrowMsgSizes {
    #[prost(int32, tag = "2")]
    compression: i32,
    #[prost(uint64, tag = "3")]
    uncompressed_size: u64,
    #[prost(bytes = "vec", tag = "5")]
    payload: Vec<u8>,
}

/// Checks an Arrow message's sizes before rerun allocates from them: the LZ4
/// size (at most 255x the compressed bytes, LZ4's largest ratio) and each
/// Arrow IPC message's metadata and body lengths against the bytes there are.
fn check_arrow_msg(frame: &[u8]) -> Result<(), String> {
    use prost::Message as _;
    const LZ4: i32 = 2;
    let msg = ArrowMsgSizes::decode(frame).map_err(|e| format!("not a rerun ArrowMsg: {e}"))?;
    let decompressed;
    let ipc: &[u8] = if msg.compression == LZ4 {
        let most = 255 * msg.payload.len() as u64 + 64;
        if msg.uncompressed_size > most {
            return Err(format!("says it decompresses to {} bytes from {}: corrupt", msg.uncompressed_size, msg.payload.len()));
        }
        let mut out = vec![0u8; msg.uncompressed_size as usize];
        let n = lz4_flex::block::decompress_into(&msg.payload, &mut out).map_err(|e| format!("LZ4: {e}"))?;
        out.truncate(n);
        decompressed = out;
        &decompressed
    } else {
        &msg.payload
    };
    let mut at = 0usize;
    let i32_at = |o: usize| ipc.get(o..o + 4).map(|b| i32::from_le_bytes(b.try_into().unwrap()));
    while let Some(mut meta_len) = i32_at(at) {
        at += 4;
        if meta_len == -1 {
            // Continuation marker, then the length.
            meta_len = i32_at(at).ok_or("Arrow IPC: a continuation marker without a length")?;
            at += 4;
        }
        if meta_len == 0 {
            break;
        }
        let meta = usize::try_from(meta_len)
            .ok()
            .and_then(|l| ipc.get(at..at + l))
            .ok_or_else(|| format!("Arrow IPC: metadata of {meta_len} bytes at byte {at} of {}", ipc.len()))?;
        let message = arrow_ipc::root_as_message(meta).map_err(|e| format!("Arrow IPC: bad message metadata: {e}"))?;
        at += meta.len();
        let body = message.bodyLength();
        let left = ipc.len() - at;
        if body < 0 || body as u64 > left as u64 {
            return Err(format!("Arrow IPC: a message body of {body} bytes with {left} left: corrupt"));
        }
        at += body as usize;
    }
    Ok(())
}

thread_local! {
    static QUIET_PANICS: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic inside it into `Err(message)` without the panic
/// hook printing it (the default hook still prints every other panic).
fn quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET_PANICS.with(|q| q.get()) {
                default(info)
            }
        }));
    });
    QUIET_PANICS.with(|q| q.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET_PANICS.with(|q| q.set(false));
    result.map_err(|e| e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_else(|| "a panic".into()))
}

fn read_mcap(path: &Path, bytes: &[u8]) -> Result<Recording, RecordError> {
    let mut description = None;
    let mut summary = None;
    let mut steps = Vec::new();
    let mut metrics = Vec::new();
    let mut streams = BTreeMap::new();
    // Topic -> the first image on it, for the four map topics.
    let mut images: BTreeMap<String, foxglove::messages::RawImage> = BTreeMap::new();
    for rec in mcap::read::LinearReader::new(bytes).map_err(|e| RecordError::format(path, e))? {
        let rec = rec.map_err(|e| RecordError::format(path, e))?;
        match rec {
            mcap::records::Record::Metadata(m) if m.name == RUN_METADATA => {
                let json = m.metadata.get("description_json").ok_or_else(|| RecordError::format(path, "run metadata lacks description_json"))?;
                description = Some(serde_json::from_str::<RunDescription>(json).map_err(|e| RecordError::format(path, e))?);
            }
            mcap::records::Record::Metadata(m) if m.name == SUMMARY_METADATA => {
                summary = m.metadata.get("summary_json").and_then(|s| serde_json::from_str(s).ok());
            }
            _ => {}
        }
    }
    for msg in mcap::MessageStream::new(bytes).map_err(|e| RecordError::format(path, e))? {
        let msg = msg.map_err(|e| RecordError::format(path, e))?;
        *streams.entry(msg.channel.topic.clone()).or_insert(0) += 1;
        match msg.channel.topic.as_str() {
            "/cloth" => {
                use prost::Message;
                let pc = foxglove::messages::PointCloud::decode(&msg.data[..]).map_err(|e| RecordError::format(path, e))?;
                steps.push(RecordedStep {
                    step: msg.sequence as u64,
                    positions: cloud_positions(&pc).map_err(|m| RecordError::format(path, format!("/cloth message {}: {m}", msg.sequence)))?,
                });
            }
            t if t.starts_with("/maps/") && !images.contains_key(t) => {
                use prost::Message;
                let img = foxglove::messages::RawImage::decode(&msg.data[..]).map_err(|e| RecordError::format(path, e))?;
                images.insert(t.to_string(), img);
            }
            t if t == METRICS_TOPIC => {
                let v: serde_json::Value = serde_json::from_slice(&msg.data).map_err(|e| RecordError::format(path, e))?;
                metrics.push(flatten(&v));
            }
            _ => {}
        }
    }
    let description = description.ok_or_else(|| RecordError::format(path, "no clothbench.run metadata"))?;
    // Message sequence numbers are global; the step of each /cloth message is
    // recovered from the metrics (step 0 is the initial state, first).
    let recorded: Vec<u64> = std::iter::once(0).chain(metrics.iter().map(|m| m.get("step").copied().unwrap_or(0.0) as u64)).collect();
    if recorded.len() != steps.len() {
        return Err(RecordError::format(path, format!("{} cloth messages but {} recorded steps", steps.len(), recorded.len())));
    }
    for (s, k) in steps.iter_mut().zip(recorded) {
        s.step = k;
    }
    let maps = recorded_maps(path, &images)?;
    Ok(Recording { format: "mcap", description, steps, metrics, streams, summary, maps, blueprint_views: Vec::new(), blueprint_contents: BTreeMap::new() })
}

/// The four map images, checked for size and encoding.
fn recorded_maps(path: &Path, images: &BTreeMap<String, foxglove::messages::RawImage>) -> Result<Option<RecordedMaps>, RecordError> {
    if images.is_empty() {
        return Ok(None);
    }
    let get = |topic: &str, encoding: &str| -> Result<&foxglove::messages::RawImage, RecordError> {
        let img = images.get(topic).ok_or_else(|| RecordError::format(path, format!("{topic}: missing beside the other map topics")))?;
        let r = img.width as usize;
        let texel = if encoding == "32FC3" { 12 } else { 4 };
        if img.encoding != encoding || img.height != img.width || img.data.len() != texel * r * r {
            return Err(RecordError::format(
                path,
                format!("{topic}: expected a square {encoding} image, got {}x{} {} with {} bytes", img.width, img.height, img.encoding, img.data.len()),
            ));
        }
        Ok(img)
    };
    let depth = |img: &foxglove::messages::RawImage| img.data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect::<Vec<_>>();
    let normal = |img: &foxglove::messages::RawImage| img.data.chunks_exact(4).map(|b| [b[0], b[1], b[2], b[3]]).collect::<Vec<_>>();
    let (fd, bd) = (get("/maps/front/depth", "32FC1")?, get("/maps/back/depth", "32FC1")?);
    let (fnm, bnm) = (get("/maps/front/normal", "rgba8")?, get("/maps/back/normal", "rgba8")?);
    if [bd.width, fnm.width, bnm.width].iter().any(|w| *w != fd.width) {
        return Err(RecordError::format(path, "the four /maps images differ in size"));
    }
    // The velocity maps: both or neither, the others' size.
    let velocity = |topic: &str| -> Result<Vec<[f32; 3]>, RecordError> {
        if !images.contains_key("/maps/front/velocity") && !images.contains_key("/maps/back/velocity") {
            return Ok(Vec::new());
        }
        let img = get(topic, "32FC3")?;
        if img.width != fd.width {
            return Err(RecordError::format(path, format!("{topic}: {} pixels wide beside depth maps of {}", img.width, fd.width)));
        }
        Ok(img.data.chunks_exact(12).map(|b| [0, 4, 8].map(|o| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]))).collect())
    };
    Ok(Some(RecordedMaps {
        resolution: fd.width,
        front_depth: depth(fd),
        back_depth: depth(bd),
        front_normal: normal(fnm),
        back_normal: normal(bnm),
        front_velocity: velocity("/maps/front/velocity")?,
        back_velocity: velocity("/maps/back/velocity")?,
    }))
}

/// The x y z (f32, at offsets 0, 4, 8) of every point of a cloth point
/// cloud, checked: a stride under 12 bytes or data not a whole number of
/// The viewer layout's views as the blueprint store holds them: each
/// view's name at its entity path, its contents at that path +
/// "/ViewContents".
#[derive(Default)]
struct Layout {
    views: Vec<String>,
    names: BTreeMap<String, String>,
    queries: BTreeMap<String, Vec<String>>,
}

impl Layout {
    fn take(&mut self, chunk: &rerun::log::Chunk) {
        use rerun::external::re_sdk_types::blueprint::{archetypes, components::QueryExpression};
        let path = chunk.entity_path().to_string();
        for name in chunk.iter_component::<rerun::components::Name>(archetypes::ViewBlueprint::descriptor_display_name().component) {
            self.views.extend(name.iter().map(|n| n.as_str().to_string()));
            if let Some(n) = name.last() {
                self.names.insert(path.clone(), n.as_str().to_string());
            }
        }
        for q in chunk.iter_component::<QueryExpression>(archetypes::ViewContents::descriptor_query().component) {
            self.queries.insert(path.trim_end_matches("/ViewContents").to_string(), q.iter().map(|e| e.as_str().to_string()).collect());
        }
    }

    /// Each named view's query expressions, by name.
    fn contents(&self) -> BTreeMap<String, Vec<String>> {
        self.names.iter().filter_map(|(path, name)| self.queries.get(path).map(|q| (name.clone(), q.clone()))).collect()
    }
}

/// points is an error, never an out-of-bounds read.
fn cloud_positions(pc: &foxglove::messages::PointCloud) -> Result<Vec<[f32; 3]>, String> {
    let stride = pc.point_stride as usize;
    let data = &pc.data;
    if stride < 12 {
        return Err(format!("point_stride {stride}: expected at least 12 bytes (x y z as f32)"));
    }
    if data.len() % stride != 0 {
        return Err(format!("{} bytes of data is not a whole number of {stride}-byte points", data.len()));
    }
    let f = |o: usize| f32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
    Ok(data.chunks_exact(stride).enumerate().map(|(k, _)| [f(k * stride), f(k * stride + 4), f(k * stride + 8)]).collect())
}

fn flatten(v: &serde_json::Value) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    if let Some(o) = v.as_object() {
        for (k, x) in o {
            if let Some(f) = x.as_f64() {
                out.insert(k.clone(), f);
            } else if let Some(inner) = x.as_object() {
                for (k2, y) in inner {
                    if let Some(f) = y.as_f64() {
                        out.insert(format!("{k}/{k2}"), f);
                    }
                }
            }
        }
    }
    out
}

fn json_block(text: &str) -> Option<&str> {
    let start = text.find(DESCRIPTION_MARKER)? + DESCRIPTION_MARKER.len();
    let end = text[start..].rfind("\n```")? + start;
    Some(&text[start..end])
}

fn read_rrd(path: &Path, bytes: &[u8]) -> Result<Recording, RecordError> {
    use rerun::components::{Position3D, Scalar, Text};
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    let mut description = None;
    let mut summary = None;
    let mut steps: BTreeMap<u64, Vec<[f32; 3]>> = BTreeMap::new();
    let mut metrics: BTreeMap<u64, BTreeMap<String, f64>> = BTreeMap::new();
    let mut streams = BTreeMap::new();
    let positions_id = rerun::Mesh3D::descriptor_vertex_positions().component;
    let text_id = rerun::TextDocument::descriptor_text().component;
    let scalar_id = rerun::Scalars::descriptor_scalars().component;
    let step_tl = rerun::TimelineName::from("step");
    let mut layout = Layout::default();
    for msg in DecoderApp::decode_lazy(bytes) {
        let msg = msg.map_err(|e| RecordError::format(path, e))?;
        let LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| RecordError::format(path, e))?;
        // The viewer layout is a store of its own: its views' names, nothing else.
        if store.kind() == rerun::StoreKind::Blueprint {
            layout.take(&chunk);
            continue;
        }
        let entity = chunk.entity_path().to_string();
        let entity = entity.trim_start_matches('/').to_string();
        *streams.entry(entity.clone()).or_insert(0) += chunk.num_rows();
        if entity == DESCRIPTION_ENTITY || entity == "run/summary" {
            for t in chunk.iter_component::<Text>(text_id) {
                if let Some(text) = t.first() {
                    let block = json_block(text.as_str()).ok_or_else(|| RecordError::format(path, "run description without JSON"))?;
                    if entity == DESCRIPTION_ENTITY {
                        description = Some(serde_json::from_str::<RunDescription>(block).map_err(|e| RecordError::format(path, e))?);
                    } else {
                        summary = serde_json::from_str(block).ok();
                    }
                }
            }
        } else if entity == CLOTH_ENTITY {
            let idx: Vec<_> = chunk.iter_component_indices(step_tl, positions_id).collect();
            for ((t, _), p) in idx.into_iter().zip(chunk.iter_component::<Position3D>(positions_id)) {
                steps.insert(t.as_i64() as u64, p.iter().map(|q| [q.x(), q.y(), q.z()]).collect());
            }
        } else if let Some(name) = entity.strip_prefix("metrics/") {
            let idx: Vec<_> = chunk.iter_component_indices(step_tl, scalar_id).collect();
            for ((t, _), v) in idx.into_iter().zip(chunk.iter_component::<Scalar>(scalar_id)) {
                if let Some(s) = v.first() {
                    let step = t.as_i64() as u64;
                    let m = metrics.entry(step).or_default();
                    m.insert("step".into(), step as f64);
                    m.insert(name.to_string(), s.0 .0);
                }
            }
        }
    }
    let description = description.ok_or_else(|| RecordError::format(path, "no run/description entity"))?;
    Ok(Recording {
        format: "rrd",
        description,
        steps: steps.into_iter().map(|(step, positions)| RecordedStep { step, positions }).collect(),
        metrics: metrics.into_values().collect(),
        streams,
        summary,
        // Rerun's images are not decoded here: a replay rasterises its own maps.
        maps: None,
        blueprint_contents: layout.contents(),
        blueprint_views: layout.views,
    })
}

#[cfg(test)]
mod tests {
    use super::cloud_positions;
    use foxglove::messages::PointCloud;

    /// Guards `inspect` on an MCAP whose point stride is 0 (a division by zero) or under 12 (an out-of-bounds read).
    #[test]
    fn a_point_cloud_with_a_bad_stride_is_an_error_not_a_panic() {
        for stride in [0u32, 4, 11] {
            let pc = PointCloud { point_stride: stride, data: vec![0u8; 24].into(), ..Default::default() };
            let e = cloud_positions(&pc).unwrap_err();
            assert!(e.contains("point_stride") && e.contains("at least 12"), "{e}");
        }
        let pc = PointCloud { point_stride: 12, data: vec![0u8; 30].into(), ..Default::default() };
        assert!(cloud_positions(&pc).unwrap_err().contains("whole number"));
        let pc = PointCloud { point_stride: 16, data: vec![0u8; 32].into(), ..Default::default() };
        assert_eq!(cloud_positions(&pc).unwrap().len(), 2);
    }
}
