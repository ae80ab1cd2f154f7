//! Epic's Live Link Face CSV, as the iPhone app records it and Unreal's importer reads it:
//! `Timecode,BlendShapeCount,` then the 52 blendshapes in PascalCase in the app's own order, then
//! nine head and eye rotation columns; `BlendShapeCount` is 61; timecodes are `HH:MM:SS:FF.mmm`.

use facetalk_core::Motion;
use facetalk_core::arkit::{ARKIT_NAMES, pascal_case};

/// The head and eye rotation columns that follow the blendshapes.
pub const ROTATION_COLUMNS: [&str; 9] = [
    "HeadYaw",
    "HeadPitch",
    "HeadRoll",
    "LeftEyeYaw",
    "LeftEyePitch",
    "LeftEyeRoll",
    "RightEyeYaw",
    "RightEyePitch",
    "RightEyeRoll",
];

/// The 52 blendshapes in Live Link Face's column order: ARKit's, except that it lists
/// `JawRight` before `JawLeft` and `MouthRight` before `MouthLeft`.
pub fn live_link_order() -> Vec<&'static str> {
    let mut names = ARKIT_NAMES.to_vec();
    let swap = |names: &mut Vec<&str>, a: &str, b: &str| {
        let (i, j) = (
            names.iter().position(|n| *n == a),
            names.iter().position(|n| *n == b),
        );
        if let (Some(i), Some(j)) = (i, j) {
            names.swap(i, j);
        }
    };
    swap(&mut names, "jawLeft", "jawRight");
    swap(&mut names, "mouthLeft", "mouthRight");
    names
}

/// `HH:MM:SS:FF.mmm` of frame `index` at `fps`: hours, minutes, seconds, the frame within the
/// second and the sub-frame fraction in thousandths.
pub fn timecode(index: usize, fps: f32) -> String {
    let (total_secs, frame, thousandths) = if fps.fract() == 0.0 && fps >= 1.0 {
        // Integer rates (the common case) in exact integer arithmetic.
        let rate = fps as u64;
        (index as u64 / rate, index as u64 % rate, 0)
    } else {
        let secs = index as f64 / f64::from(fps);
        let whole = secs.floor();
        let frames = (secs - whole) * f64::from(fps);
        let thousandths = ((frames - frames.floor()) * 1000.0).round().min(999.0);
        (whole as u64, frames.floor() as u64, thousandths as u64)
    };
    format!(
        "{:02}:{:02}:{:02}:{frame:02}.{thousandths:03}",
        total_secs / 3600,
        (total_secs / 60) % 60,
        total_secs % 60,
    )
}

/// The motion as a Live Link Face CSV. Channels are matched by name (channels the motion lacks
/// are 0). Head and eye rotations are written as 0: facetalk does not animate head pose, and eye
/// direction is carried by the `eyeLook*` blendshapes.
pub fn to_csv(motion: &Motion) -> String {
    let order = live_link_order();
    let (frames, _) = motion.remap(&order);
    let mut out = String::from("Timecode,BlendShapeCount");
    for name in &order {
        out.push(',');
        out.push_str(&pascal_case(name));
    }
    for name in ROTATION_COLUMNS {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    let count = order.len() + ROTATION_COLUMNS.len();
    for (t, frame) in frames.iter().enumerate() {
        out.push_str(&timecode(t, motion.fps));
        out.push_str(&format!(",{count}"));
        for w in frame {
            out.push_str(&format!(",{w:.6}"));
        }
        for _ in ROTATION_COLUMNS {
            out.push_str(",0");
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_rows_follow_live_link() {
        let names: Vec<String> = ARKIT_NAMES.iter().map(|n| n.to_string()).collect();
        let mut frame = vec![0.0; 52];
        frame[facetalk_core::arkit::index_of("jawLeft").unwrap()] = 0.25;
        let motion = Motion::new(30.0, names, vec![frame.clone(), frame]).unwrap();
        let csv = to_csv(&motion);
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(header.len(), 2 + 61);
        assert_eq!(
            &header[16..20],
            &["JawForward", "JawRight", "JawLeft", "JawOpen"]
        );
        assert_eq!(&header[23..25], &["MouthRight", "MouthLeft"]);
        assert_eq!(header[62], "RightEyeRoll");
        let row: Vec<&str> = lines.nth(1).unwrap().split(',').collect();
        assert_eq!(row[0], "00:00:00:01.000");
        assert_eq!(row[1], "61");
        assert_eq!(row[18], "0.250000");
        assert_eq!(row.len(), header.len());
    }

    #[test]
    fn timecodes() {
        assert_eq!(timecode(0, 30.0), "00:00:00:00.000");
        assert_eq!(timecode(29, 30.0), "00:00:00:29.000");
        assert_eq!(timecode(30 * 3661 + 5, 30.0), "01:01:01:05.000");
        assert_eq!(timecode(1, 60.0), "00:00:00:01.000");
        assert_eq!(timecode(3, 29.97), "00:00:00:03.000");
        assert_eq!(timecode(30, 29.97), "00:00:01:00.030");
    }
}
