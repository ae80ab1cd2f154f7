//! ARPAbet phones, timed phone segments, and the phone-alignment TSV format.
//!
//! The TSV format has one segment per line, `start<TAB>end<TAB>phone`, times in seconds; columns may
//! also be separated by any whitespace. With exactly three tab-separated columns the label may be
//! empty, which is silence. Blank lines and lines starting with `#` are ignored. Phone labels are
//! case-insensitive and vowels may carry an ARPAbet stress digit (`AH0`, `ah1`, `IY2`).
//!
//! What is an error and what is tolerated (the same rules apply to segments given in code, see
//! [`normalize_segments`]):
//!
//! - a time that is not a finite number ≥ 0, an end before its start, an unknown label, a stress
//!   digit on a consonant or silence, a wrong column count: errors;
//! - a zero-length segment (`end == start`): tolerated, as some engines emit them;
//! - a segment starting up to [`OVERLAP_TOLERANCE_SECS`] (5 ms) before the previous one ends, the
//!   rounding noise of aligners: tolerated, its start is clamped to the previous end (and its end to
//!   its new start if the segment was shorter than the overlap);
//! - a larger overlap, or a segment starting before the previous one started: errors;
//! - gaps between segments: tolerated, and animated as silence.

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

/// Overlap between consecutive segments that is clamped rather than rejected, in seconds.
pub const OVERLAP_TOLERANCE_SECS: f64 = 0.005;

/// One of the 39 ARPAbet phones of the CMU Pronouncing Dictionary, silence, or spoken noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phone {
    /// `AA` as in "odd".
    Aa,
    /// `AE` as in "at".
    Ae,
    /// `AH` as in "hut" (and the reduced schwa, `AH0`).
    Ah,
    /// `AO` as in "ought".
    Ao,
    /// `AW` as in "cow" (diphthong).
    Aw,
    /// `AY` as in "hide" (diphthong).
    Ay,
    /// `B` as in "be".
    B,
    /// `CH` as in "cheese".
    Ch,
    /// `D` as in "dee".
    D,
    /// `DH` as in "thee".
    Dh,
    /// `EH` as in "Ed".
    Eh,
    /// `ER` as in "hurt".
    Er,
    /// `EY` as in "ate" (diphthong).
    Ey,
    /// `F` as in "fee".
    F,
    /// `G` as in "green".
    G,
    /// `HH` as in "he".
    Hh,
    /// `IH` as in "it".
    Ih,
    /// `IY` as in "eat".
    Iy,
    /// `JH` as in "gee".
    Jh,
    /// `K` as in "key".
    K,
    /// `L` as in "lee".
    L,
    /// `M` as in "me".
    M,
    /// `N` as in "knee".
    N,
    /// `NG` as in "ping".
    Ng,
    /// `OW` as in "oat" (diphthong).
    Ow,
    /// `OY` as in "toy" (diphthong).
    Oy,
    /// `P` as in "pee".
    P,
    /// `R` as in "read".
    R,
    /// `S` as in "sea".
    S,
    /// `SH` as in "she".
    Sh,
    /// `T` as in "tea".
    T,
    /// `TH` as in "theta".
    Th,
    /// `UH` as in "hood".
    Uh,
    /// `UW` as in "two".
    Uw,
    /// `V` as in "vee".
    V,
    /// `W` as in "we".
    W,
    /// `Y` as in "yield".
    Y,
    /// `Z` as in "zee".
    Z,
    /// `ZH` as in "seizure".
    Zh,
    /// Silence or a pause: labels `sil`, `sp`, `pau`, or an empty label.
    Sil,
    /// Spoken noise (`spn`, which aligners such as MFA emit for out-of-vocabulary speech): speech
    /// of unknown content, animated as a relaxed, slightly open mouth.
    Spn,
}

impl Phone {
    /// All phones: the 39 ARPAbet phones in alphabetical order, then [`Phone::Sil`] and [`Phone::Spn`].
    pub const ALL: [Phone; 41] = [
        Phone::Aa,
        Phone::Ae,
        Phone::Ah,
        Phone::Ao,
        Phone::Aw,
        Phone::Ay,
        Phone::B,
        Phone::Ch,
        Phone::D,
        Phone::Dh,
        Phone::Eh,
        Phone::Er,
        Phone::Ey,
        Phone::F,
        Phone::G,
        Phone::Hh,
        Phone::Ih,
        Phone::Iy,
        Phone::Jh,
        Phone::K,
        Phone::L,
        Phone::M,
        Phone::N,
        Phone::Ng,
        Phone::Ow,
        Phone::Oy,
        Phone::P,
        Phone::R,
        Phone::S,
        Phone::Sh,
        Phone::T,
        Phone::Th,
        Phone::Uh,
        Phone::Uw,
        Phone::V,
        Phone::W,
        Phone::Y,
        Phone::Z,
        Phone::Zh,
        Phone::Sil,
        Phone::Spn,
    ];

    /// The canonical upper-case ARPAbet symbol (`"AA"`, …), `"sil"` for silence, `"spn"` for noise.
    pub fn symbol(self) -> &'static str {
        match self {
            Phone::Aa => "AA",
            Phone::Ae => "AE",
            Phone::Ah => "AH",
            Phone::Ao => "AO",
            Phone::Aw => "AW",
            Phone::Ay => "AY",
            Phone::B => "B",
            Phone::Ch => "CH",
            Phone::D => "D",
            Phone::Dh => "DH",
            Phone::Eh => "EH",
            Phone::Er => "ER",
            Phone::Ey => "EY",
            Phone::F => "F",
            Phone::G => "G",
            Phone::Hh => "HH",
            Phone::Ih => "IH",
            Phone::Iy => "IY",
            Phone::Jh => "JH",
            Phone::K => "K",
            Phone::L => "L",
            Phone::M => "M",
            Phone::N => "N",
            Phone::Ng => "NG",
            Phone::Ow => "OW",
            Phone::Oy => "OY",
            Phone::P => "P",
            Phone::R => "R",
            Phone::S => "S",
            Phone::Sh => "SH",
            Phone::T => "T",
            Phone::Th => "TH",
            Phone::Uh => "UH",
            Phone::Uw => "UW",
            Phone::V => "V",
            Phone::W => "W",
            Phone::Y => "Y",
            Phone::Z => "Z",
            Phone::Zh => "ZH",
            Phone::Sil => "sil",
            Phone::Spn => "spn",
        }
    }

    /// Whether this is one of the 15 ARPAbet vowels (diphthongs included), the phones that carry
    /// stress.
    pub fn is_vowel(self) -> bool {
        matches!(
            self,
            Phone::Aa
                | Phone::Ae
                | Phone::Ah
                | Phone::Ao
                | Phone::Aw
                | Phone::Ay
                | Phone::Eh
                | Phone::Er
                | Phone::Ey
                | Phone::Ih
                | Phone::Iy
                | Phone::Ow
                | Phone::Oy
                | Phone::Uh
                | Phone::Uw
        )
    }

    /// Whether this is silence ([`Phone::Sil`]).
    pub fn is_silence(self) -> bool {
        self == Phone::Sil
    }

    /// Parses a label such as `AH0`, `ah1`, `sil` or `` (empty: silence) into the phone and its
    /// stress digit (0 unstressed, 1 primary, 2 secondary; vowels only). `None` for anything else.
    pub fn parse_label(label: &str) -> Option<(Phone, Option<u8>)> {
        let label = label.trim();
        let (base, stress) = match label.as_bytes().last() {
            Some(&digit @ b'0'..=b'2') => (&label[..label.len() - 1], Some(digit - b'0')),
            _ => (label, None),
        };
        let silence = (base.is_empty() && stress.is_none())
            || ["sil", "sp", "pau"]
                .iter()
                .any(|s| s.eq_ignore_ascii_case(base));
        let phone = if silence {
            Phone::Sil
        } else {
            *Phone::ALL
                .iter()
                .find(|p| p.symbol().eq_ignore_ascii_case(base))?
        };
        if stress.is_some() && !phone.is_vowel() {
            return None;
        }
        Some((phone, stress))
    }
}

impl fmt::Display for Phone {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

/// A label that is not a known phone (see [`Phone::parse_label`]).
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown phone `{0}`")]
pub struct UnknownPhone(pub String);

impl FromStr for Phone {
    type Err = UnknownPhone;

    /// Parses a label, ignoring its stress digit.
    fn from_str(label: &str) -> Result<Self, Self::Err> {
        Phone::parse_label(label)
            .map(|(phone, _)| phone)
            .ok_or_else(|| UnknownPhone(label.to_string()))
    }
}

/// A phone over a time interval, in seconds from the start of the utterance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhoneSegment {
    /// The phone.
    pub phone: Phone,
    /// The ARPAbet stress digit of a vowel (0 unstressed, 1 primary, 2 secondary), if given.
    pub stress: Option<u8>,
    /// Start time in seconds.
    pub start_secs: f64,
    /// End time in seconds (≥ `start_secs`).
    pub end_secs: f64,
}

impl PhoneSegment {
    /// A segment without stress information.
    pub fn new(phone: Phone, start_secs: f64, end_secs: f64) -> Self {
        Self {
            phone,
            stress: None,
            start_secs,
            end_secs,
        }
    }

    /// Duration in seconds.
    pub fn duration_secs(&self) -> f64 {
        self.end_secs - self.start_secs
    }
}

/// Why a sequence of segments is not a valid, time-ordered alignment.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum SegmentProblem {
    /// A start or end time that is negative, infinite or NaN.
    #[error("time {0} is not a finite number of seconds ≥ 0")]
    BadTime(f64),
    /// The end is before the start.
    #[error("end {end} s is before start {start} s")]
    EndBeforeStart {
        /// Start time in seconds.
        start: f64,
        /// End time in seconds.
        end: f64,
    },
    /// The segment starts more than [`OVERLAP_TOLERANCE_SECS`] before the previous one ends.
    #[error(
        "starts at {start} s, overlapping the previous segment, which ends at {previous_end} s"
    )]
    Overlap {
        /// Start time of this segment.
        start: f64,
        /// End time of the previous segment.
        previous_end: f64,
    },
    /// The segment starts before the previous one starts.
    #[error(
        "starts at {start} s, before the previous segment's start {previous_start} s (segments must be sorted)"
    )]
    Unsorted {
        /// Start time of this segment.
        start: f64,
        /// Start time of the previous segment.
        previous_start: f64,
    },
}

/// Checks that segments are a time-ordered alignment and clamps tolerated overlaps (see the module
/// documentation). On error, returns the index of the first offending segment and the problem.
pub fn normalize_segments(segments: &mut [PhoneSegment]) -> Result<(), (usize, SegmentProblem)> {
    let mut previous: Option<(f64, f64)> = None;
    for (index, segment) in segments.iter_mut().enumerate() {
        for time in [segment.start_secs, segment.end_secs] {
            if !(time.is_finite() && time >= 0.0) {
                return Err((index, SegmentProblem::BadTime(time)));
            }
        }
        if segment.end_secs < segment.start_secs {
            return Err((
                index,
                SegmentProblem::EndBeforeStart {
                    start: segment.start_secs,
                    end: segment.end_secs,
                },
            ));
        }
        if let Some((previous_start, previous_end)) = previous {
            if segment.start_secs < previous_start {
                return Err((
                    index,
                    SegmentProblem::Unsorted {
                        start: segment.start_secs,
                        previous_start,
                    },
                ));
            }
            if segment.start_secs < previous_end - OVERLAP_TOLERANCE_SECS {
                return Err((
                    index,
                    SegmentProblem::Overlap {
                        start: segment.start_secs,
                        previous_end,
                    },
                ));
            }
            if segment.start_secs < previous_end {
                segment.start_secs = previous_end;
                segment.end_secs = segment.end_secs.max(previous_end);
            }
        }
        previous = Some((segment.start_secs, segment.end_secs));
    }
    Ok(())
}

/// What is wrong with one line of a phone TSV file.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum ParseErrorKind {
    /// Not three columns.
    #[error("expected 3 columns (start, end, phone), found {0}")]
    Columns(usize),
    /// A start or end column that is not a number.
    #[error("{column} `{text}` is not a number")]
    BadNumber {
        /// `"start"` or `"end"`.
        column: &'static str,
        /// The column's text.
        text: String,
    },
    /// A phone label that is not known.
    #[error(transparent)]
    UnknownPhone(#[from] UnknownPhone),
    /// Times that do not form a valid alignment.
    #[error(transparent)]
    Segment(#[from] SegmentProblem),
}

/// An error in a phone TSV file, with its 1-based line number.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("line {line}: {kind}")]
pub struct ParseError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub kind: ParseErrorKind,
}

/// Parses the phone TSV format (see the module documentation) into time-ordered segments.
pub fn parse_phone_tsv(text: &str) -> Result<Vec<PhoneSegment>, ParseError> {
    let mut segments = Vec::new();
    let mut lines = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        if raw.trim().is_empty() || raw.trim_start().starts_with('#') {
            continue;
        }
        // Keep tabs: a trailing one delimits an empty (silence) label.
        let content = raw.trim_matches(|c: char| c.is_whitespace() && c != '\t');
        let fail = |kind: ParseErrorKind| ParseError { line, kind };
        // Three tab-separated columns may have an empty (silence) label; otherwise any run of
        // whitespace separates columns.
        let tabbed: Vec<&str> = content.split('\t').map(str::trim).collect();
        let columns = if tabbed.len() == 3 {
            tabbed
        } else {
            content.split_whitespace().collect()
        };
        let [start, end, label] = columns[..] else {
            return Err(fail(ParseErrorKind::Columns(columns.len())));
        };
        let number = |column: &'static str, text: &str| {
            text.parse::<f64>().map_err(|_| {
                fail(ParseErrorKind::BadNumber {
                    column,
                    text: text.to_string(),
                })
            })
        };
        let start_secs = number("start", start)?;
        let end_secs = number("end", end)?;
        let (phone, stress) = Phone::parse_label(label)
            .ok_or_else(|| fail(UnknownPhone(label.to_string()).into()))?;
        segments.push(PhoneSegment {
            phone,
            stress,
            start_secs,
            end_secs,
        });
        lines.push(line);
    }
    normalize_segments(&mut segments).map_err(|(index, problem)| ParseError {
        line: lines[index],
        kind: problem.into(),
    })?;
    Ok(segments)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_parse_in_any_case_with_stress() {
        assert_eq!(Phone::parse_label("AH0"), Some((Phone::Ah, Some(0))));
        assert_eq!(Phone::parse_label("ah1"), Some((Phone::Ah, Some(1))));
        assert_eq!(Phone::parse_label("Iy2"), Some((Phone::Iy, Some(2))));
        assert_eq!(Phone::parse_label("ng"), Some((Phone::Ng, None)));
        for silence in ["sil", "SIL", "sp", "pau", ""] {
            assert_eq!(Phone::parse_label(silence), Some((Phone::Sil, None)));
        }
        assert_eq!(Phone::parse_label("spn"), Some((Phone::Spn, None)));
        for bad in ["B1", "sil0", "AH3", "AH01", "XX", "0", "a h"] {
            assert_eq!(Phone::parse_label(bad), None, "{bad}");
        }
        for phone in Phone::ALL {
            assert_eq!(phone.symbol().parse::<Phone>(), Ok(phone));
            assert_eq!(phone.to_string().to_lowercase().parse::<Phone>(), Ok(phone));
        }
        assert_eq!(Phone::ALL.iter().filter(|p| p.is_vowel()).count(), 15);
    }

    #[test]
    fn good_file() {
        let text = "# phones of \"bob\"\n\
                    0.00\t0.10\tsil\n\
                    \n\
                    0.10\t0.18\tb\n\
                    0.18 0.30   AA1\n\
                    0.30\t0.30 D\n\
                    0.30\t0.38\tB\r\n\
                    0.38\t0.60\t\n";
        let segments = parse_phone_tsv(text).unwrap();
        let phones: Vec<_> = segments.iter().map(|s| (s.phone, s.stress)).collect();
        assert_eq!(
            phones,
            [
                (Phone::Sil, None),
                (Phone::B, None),
                (Phone::Aa, Some(1)),
                (Phone::D, None),
                (Phone::B, None),
                (Phone::Sil, None)
            ]
        );
        assert_eq!(segments[2].start_secs, 0.18);
        assert_eq!(segments[5].end_secs, 0.60);
    }

    #[test]
    fn tiny_overlaps_are_clamped_and_gaps_kept() {
        let segments = parse_phone_tsv("0 0.1 M\n0.097 0.2 AA\n0.25 0.3 M\n").unwrap();
        assert_eq!(segments[1].start_secs, 0.1);
        assert_eq!(segments[2].start_secs, 0.25);
        // A segment shorter than its tolerated overlap collapses to zero length.
        let segments = parse_phone_tsv("0 0.1 M\n0.097 0.099 AA\n").unwrap();
        assert_eq!((segments[1].start_secs, segments[1].end_secs), (0.1, 0.1));
    }

    fn error(text: &str) -> ParseError {
        parse_phone_tsv(text).unwrap_err()
    }

    #[test]
    fn errors_name_the_line() {
        let head = "# header\n0 0.1 sil\n";
        let e = error(&format!("{head}0.1 0.2\n"));
        assert_eq!((e.line, e.kind), (3, ParseErrorKind::Columns(2)));
        let e = error(&format!("{head}0.1 0.2 AA extra\n"));
        assert_eq!((e.line, e.kind), (3, ParseErrorKind::Columns(4)));
        let e = error(&format!("{head}0.1 abc AA\n"));
        assert_eq!(e.line, 3);
        assert!(matches!(
            e.kind,
            ParseErrorKind::BadNumber { column: "end", .. }
        ));
        assert!(e.to_string().contains("line 3") && e.to_string().contains("abc"));
        let e = error(&format!("{head}\n0.1 0.2 QQ\n"));
        assert_eq!(e.line, 4);
        assert_eq!(e.kind, UnknownPhone("QQ".into()).into());
        let e = error(&format!("{head}0.3 0.2 AA\n"));
        assert_eq!(e.line, 3);
        assert!(matches!(
            e.kind,
            ParseErrorKind::Segment(SegmentProblem::EndBeforeStart { .. })
        ));
        let e = error(&format!("{head}-0.1 0.2 AA\n"));
        assert!(matches!(
            e.kind,
            ParseErrorKind::Segment(SegmentProblem::BadTime(_))
        ));
        let e = error(&format!("{head}0.1 inf AA\n"));
        assert_eq!(e.line, 3);
        let e = error(&format!("{head}0.05 0.2 AA\n"));
        assert_eq!(e.line, 3);
        assert!(matches!(
            e.kind,
            ParseErrorKind::Segment(SegmentProblem::Overlap { .. })
        ));
        let e = error(&format!("{head}0.1 0.2 AA\n0.0 0.05 B\n"));
        assert_eq!(e.line, 4);
        assert!(matches!(
            e.kind,
            ParseErrorKind::Segment(SegmentProblem::Unsorted { .. })
        ));
        let e = error("0 0.1 B1\n");
        assert_eq!(e.line, 1);
    }

    #[test]
    fn code_segments_follow_the_same_rules() {
        let mut ok = [
            PhoneSegment::new(Phone::M, 0.0, 0.1),
            PhoneSegment::new(Phone::Aa, 0.1, 0.1),
        ];
        assert!(normalize_segments(&mut ok).is_ok());
        let mut bad = [
            PhoneSegment::new(Phone::M, 0.0, 0.1),
            PhoneSegment::new(Phone::Aa, f64::NAN, 0.2),
        ];
        assert!(matches!(
            normalize_segments(&mut bad),
            Err((1, SegmentProblem::BadTime(_)))
        ));
    }
}
