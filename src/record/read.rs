//! Reading a recording back: what it holds, and whether its images decode.

use super::IMAGE_TOPIC;
use anyhow::{Context, Result, bail};
use base64::Engine as _;
use std::collections::BTreeMap;
use std::path::Path;

/// What an MCAP file holds, as read back message by message.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ReadBack {
    /// Messages per topic (every channel of the summary, with 0 for a silent one).
    pub messages: BTreeMap<String, u64>,
    /// The schema name of each topic's channel (`""` for a channel without a schema).
    pub schemas: BTreeMap<String, String>,
    /// `/camera/image` messages whose base64 PNG decoded.
    pub images_decoded: usize,
    /// The first and last log time in nanoseconds, if there are messages.
    pub log_time_range_ns: Option<(u64, u64)>,
}

/// Reads the MCAP file `path` and decodes every `/camera/image` message's PNG (any failure is
/// an error naming the file; a file that is not MCAP says so).
pub fn read_summary(path: &Path) -> Result<ReadBack> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!("{} is not an MCAP file (it does not start with the MCAP magic bytes)", path.display());
    }
    let mut back = ReadBack::default();
    // The summary lists every channel, also those without messages.
    if let Some(summary) =
        mcap::Summary::read(&bytes).with_context(|| format!("reading the summary of {}", path.display()))?
    {
        for channel in summary.channels.values() {
            back.messages.entry(channel.topic.clone()).or_insert(0);
            let schema = channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            back.schemas.insert(channel.topic.clone(), schema);
        }
    }
    let stream = mcap::MessageStream::new(&bytes).with_context(|| format!("reading {}", path.display()))?;
    for message in stream {
        let message = message.with_context(|| format!("reading a message of {}", path.display()))?;
        let topic = &message.channel.topic;
        *back.messages.entry(topic.clone()).or_insert(0) += 1;
        back.schemas
            .entry(topic.clone())
            .or_insert_with(|| message.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default());
        back.log_time_range_ns = Some(match back.log_time_range_ns {
            None => (message.log_time, message.log_time),
            Some((a, b)) => (a.min(message.log_time), b.max(message.log_time)),
        });
        if topic == IMAGE_TOPIC {
            decode_image(&message.data).with_context(|| {
                format!("{}: image message {} at {} ns", path.display(), message.sequence, message.log_time)
            })?;
            back.images_decoded += 1;
        }
    }
    Ok(back)
}

/// The image of a JSON `foxglove.CompressedImage` message.
pub fn decode_image(json: &[u8]) -> Result<image::DynamicImage> {
    #[derive(serde::Deserialize)]
    struct Compressed {
        data: String,
        format: String,
    }
    let msg: Compressed = serde_json::from_slice(json).context("parsing a foxglove.CompressedImage")?;
    let format = image::ImageFormat::from_extension(&msg.format)
        .with_context(|| format!("unknown image format `{}`", msg.format))?;
    let bytes = base64::engine::general_purpose::STANDARD.decode(msg.data.as_bytes()).context("decoding base64")?;
    image::load_from_memory_with_format(&bytes, format).with_context(|| format!("decoding the {} image", msg.format))
}
