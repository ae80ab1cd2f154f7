//! Audio files decoded by `symphonia` (feature `decode`).

use std::fs::File;
use std::io::{Cursor, Read, Seek, SeekFrom};
use std::path::Path;

use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::{MediaSource, MediaSourceStream};
use symphonia::core::meta::MetadataOptions;

use super::{Audio, AudioError, MODEL_SAMPLE_RATE};
use crate::resample::Resampler;

/// The most audio frames a file could hold per byte (low-bit-rate Vorbis at 48 kHz is about 6),
/// which caps the length a header may claim.
const MAX_FRAMES_PER_BYTE: u64 = 8;

/// Decodes an audio file to mono at [`MODEL_SAMPLE_RATE`]: channels averaged, float samples
/// beyond ±1 clipped; a NaN or infinite sample is an error ([`AudioError::NotFinite`]), as is a
/// sample rate outside 1 to 768 kHz.
pub fn load_audio_16k(path: &Path) -> Result<Audio, AudioError> {
    let io_error = |cause| AudioError::Io {
        path: path.to_path_buf(),
        cause,
    };
    let mut file = File::open(path).map_err(io_error)?;
    let stream_len = file.metadata().map_or(0, |m| m.len());
    let mut head = Vec::new();
    (&mut file)
        .take(HEAD_BYTES as u64)
        .read_to_end(&mut head)
        .map_err(io_error)?;
    file.seek(SeekFrom::Start(0)).map_err(io_error)?;
    check_wav_head(&head, path)?;
    decode(Box::new(file), stream_len, path)
}

/// Decodes the bytes of an audio file (read from an archive or an asset pack, say) to mono at
/// [`MODEL_SAMPLE_RATE`], as [`load_audio_16k`]; `path` names them in errors, and its extension,
/// if any, hints the format.
pub fn decode_audio_16k(bytes: Vec<u8>, path: &Path) -> Result<Audio, AudioError> {
    check_wav_head(&bytes[..bytes.len().min(HEAD_BYTES)], path)?;
    let stream_len = bytes.len() as u64;
    decode(Box::new(Cursor::new(bytes)), stream_len, path)
}

/// How much of the start of a file [`check_wav_head`] looks at: symphonia's probe looks for a
/// format's marker in the first MiB, and a WAV header follows its marker.
const HEAD_BYTES: usize = (1 << 20) + 4096;

/// The most channels a WAV file may declare; symphonia 0.6 reads at most 26 (32 for
/// ambisonics) anyway.
const MAX_WAV_CHANNELS: u16 = 32;

/// Refuses WAV headers that symphonia 0.6 would overflow on (a panic where overflow checks are
/// on, wrong values where not): a channel count of 0 or over [`MAX_WAV_CHANNELS`] (its block-size
/// product overflows 16 bits), and a WAVE_FORMAT_EXTENSIBLE channel mask it would "correct" by
/// shifting past 32 bits (`fix_wave_channel_mask`: too few speakers for 31 or more channels, or
/// any missing when the mask's highest bit is set). Every RIFF/WAVE header in `head` is looked
/// at (the probe skips leading junk); other files, and `fmt ` chunks not within `head`, are left
/// to symphonia.
fn check_wav_head(head: &[u8], path: &Path) -> Result<(), AudioError> {
    let starts = head
        .windows(12)
        .enumerate()
        .filter_map(|(at, w)| (w.starts_with(b"RIFF") && w.ends_with(b"WAVE")).then_some(at));
    let refuse = |detail: String| {
        Err(AudioError::Unsupported {
            path: path.to_path_buf(),
            detail,
        })
    };
    for start in starts {
        let Some(format) = wav_format(&head[start..]) else {
            continue;
        };
        if !(1..=MAX_WAV_CHANNELS).contains(&format.channels) {
            return refuse(format!(
                "the WAV header declares {} channels (1 to {MAX_WAV_CHANNELS} are read)",
                format.channels
            ));
        }
        if let Some(mask) = format.extensible_mask {
            let missing = i64::from(format.channels) - i64::from(mask.count_ones());
            if missing >= 31 || (missing > 0 && mask >> 31 == 1) {
                return refuse(format!(
                    "the channel mask {mask:#010x} cannot describe {} channels",
                    format.channels
                ));
            }
        }
    }
    Ok(())
}

/// What [`check_wav_head`] reads of a `fmt ` chunk.
struct WavFormat {
    channels: u16,
    /// The channel mask of a WAVE_FORMAT_EXTENSIBLE file.
    extensible_mask: Option<u32>,
}

/// The `fmt ` chunk of a RIFF/WAVE file, if it is within `riff`.
fn wav_format(riff: &[u8]) -> Option<WavFormat> {
    const EXTENSIBLE: u16 = 0xFFFE;
    let u16_at = |at: usize| {
        riff.get(at..at + 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
    };
    let u32_at = |at: usize| {
        riff.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let mut at = 12;
    while let (Some(id), Some(len)) = (riff.get(at..at + 4), u32_at(at + 4)) {
        let body = at + 8;
        if id == b"fmt " {
            let (tag, channels) = (u16_at(body)?, u16_at(body + 2)?);
            let extensible_mask = if tag == EXTENSIBLE {
                Some(u32_at(body + 20)?)
            } else {
                None
            };
            return Some(WavFormat {
                channels,
                extensible_mask,
            });
        }
        // Chunks are padded to an even length.
        at = body.checked_add(len as usize + len as usize % 2)?;
    }
    None
}

/// Decodes `source` (`stream_len` bytes long), named `path` in errors.
fn decode(source: Box<dyn MediaSource>, stream_len: u64, path: &Path) -> Result<Audio, AudioError> {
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
    let stream = MediaSourceStream::new(source, Default::default());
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
    let mut decoded_frames = 0u64;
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
        if let Some(i) = interleaved.iter().position(|s| !s.is_finite()) {
            let frame = decoded_frames + (i / channels) as u64;
            return Err(AudioError::NotFinite {
                path: path.to_path_buf(),
                at_secs: frame as f64 / f64::from(rate),
            });
        }
        decoded_frames += (interleaved.len() / channels) as u64;
        let resampler = match &mut mono {
            Some(r) => r,
            None => {
                let mut resampler = Resampler::new(rate).map_err(|e| unsupported(e.to_string()))?;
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
                    // Float samples beyond ±1 are clipped, as a conversion to 16 bits would.
                    .map(|frame| {
                        let sum = frame.iter().map(|s| s.clamp(-1.0, 1.0)).sum::<f32>();
                        sum / channels as f32
                    }),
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
