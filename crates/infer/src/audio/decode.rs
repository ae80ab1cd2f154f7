//! Audio files decoded by `symphonia` (feature `decode`).

use std::fs::File;
use std::path::Path;

use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::MediaSourceStream;
use symphonia::core::meta::MetadataOptions;

use super::{Audio, AudioError, MODEL_SAMPLE_RATE};
use crate::resample::Resampler;

/// The most audio frames a file could hold per byte (low-bit-rate Vorbis at 48 kHz is about 6),
/// which caps the length a header may claim.
const MAX_FRAMES_PER_BYTE: u64 = 8;

/// Decodes an audio file to mono at [`MODEL_SAMPLE_RATE`] (channels averaged).
pub fn load_audio_16k(path: &Path) -> Result<Audio, AudioError> {
    let file = File::open(path).map_err(|source| AudioError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    let unsupported = |detail: String| AudioError::Unsupported {
        path: path.to_path_buf(),
        detail,
    };
    let decode_error = |detail: String| AudioError::Decode {
        path: path.to_path_buf(),
        detail,
    };
    let mut hint = Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    let stream_len = file.metadata().map_or(0, |m| m.len());
    let stream = MediaSourceStream::new(Box::new(file), Default::default());
    let mut format = symphonia::default::get_probe()
        .probe(
            &hint,
            stream,
            FormatOptions::default(),
            MetadataOptions::default(),
        )
        .map_err(|e| unsupported(e.to_string()))?;
    let track = format
        .default_track(TrackType::Audio)
        .ok_or_else(|| unsupported("no audio track".into()))?;
    let track_id = track.id;
    // The length the container declares, to size the output once (growing it by doubling would
    // hold up to three times the samples while it copies). A damaged header may claim anything,
    // so it is capped by what the file could hold and only ever reserved, never required.
    let declared_frames = track.num_frames.map(|n| {
        let most = stream_len.saturating_mul(MAX_FRAMES_PER_BYTE);
        n.min(most)
    });
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(|| unsupported("the track has no audio parameters".into()))?;
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(params, &AudioDecoderOptions::default())
        .map_err(|e| unsupported(e.to_string()))?;

    let mut mono: Option<Resampler> = None;
    let mut interleaved: Vec<f32> = Vec::new();
    loop {
        let packet = match format.next_packet() {
            Ok(Some(packet)) => packet,
            Ok(None) => break,
            // A truncated stream ends where the data ends: keep what was decoded.
            Err(SymphoniaError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                break;
            }
            Err(e) => return Err(decode_error(e.to_string())),
        };
        if packet.track_id != track_id {
            continue;
        }
        let buffer = match decoder.decode(&packet) {
            Ok(buffer) => buffer,
            // A damaged packet is skipped, as players do.
            Err(SymphoniaError::DecodeError(_)) => continue,
            Err(e) => return Err(decode_error(e.to_string())),
        };
        let rate = buffer.spec().rate();
        let channels = buffer.spec().channels().count().max(1);
        buffer.copy_to_vec_interleaved(&mut interleaved);
        let resampler = match &mut mono {
            Some(r) => r,
            None => {
                let mut resampler =
                    Resampler::new(rate).map_err(|e| decode_error(e.to_string()))?;
                if let Some(frames) = declared_frames {
                    resampler.reserve_for(frames);
                }
                mono.insert(resampler)
            }
        };
        if resampler.input_rate() != rate {
            return Err(decode_error("the sample rate changes mid-stream".into()));
        }
        resampler
            .push(
                interleaved
                    .chunks_exact(channels)
                    .map(|frame| frame.iter().sum::<f32>() / channels as f32),
            )
            .map_err(|e| decode_error(e.to_string()))?;
    }
    let mut resampler = mono.ok_or_else(|| AudioError::Empty {
        path: path.to_path_buf(),
    })?;
    let mut samples = resampler.take();
    samples.extend(
        resampler
            .finish()
            .map_err(|e| decode_error(e.to_string()))?,
    );
    if samples.is_empty() {
        return Err(AudioError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(Audio {
        samples,
        sample_rate: MODEL_SAMPLE_RATE,
    })
}
