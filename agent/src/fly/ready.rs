//! When an autopilot is ready to be flown, the way ground software decides it: a GPS that is
//! fitted has a 3-D fix, the pre-arm checks pass where the autopilot reports them (ArduPilot's
//! SYS_STATUS pre-arm bit), and — once the frame is known — there is a position estimate. A
//! plain function of what telemetry said, so the wait in the sequence is only a loop around it.

/// What is still missing, in words (empty: ready). `gps_fix`: GPS_RAW_INT's fix type if one was
/// seen (0 means no GPS fitted: not waited for); `prearm_ok`: SYS_STATUS's pre-arm check if it
/// reports one; `position`: `None` when a position is not yet expected, else whether one came.
pub fn missing(
    gps_fix: Option<u8>,
    prearm_ok: Option<bool>,
    position: Option<bool>,
) -> Vec<String> {
    let mut m = vec![];
    if let Some(f @ 1..=2) = gps_fix {
        m.push(format!("a GPS 3-D fix (fix type {f})"));
    }
    if prearm_ok == Some(false) {
        m.push("the pre-arm checks".to_string());
    }
    if position == Some(false) {
        m.push("a position estimate (LOCAL_POSITION_NED)".to_string());
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_missing_item_is_named_and_unreported_items_are_not_waited_for() {
        assert!(missing(None, None, None).is_empty());
        assert!(
            missing(Some(0), None, Some(true)).is_empty(),
            "no GPS fitted"
        );
        assert!(missing(Some(3), Some(true), Some(true)).is_empty());
        let m = missing(Some(1), Some(false), Some(false)).join(", ");
        assert!(
            m.contains("GPS 3-D fix (fix type 1)") && m.contains("pre-arm"),
            "{m}"
        );
        assert!(m.contains("position estimate"), "{m}");
        assert_eq!(missing(Some(2), None, None).len(), 1);
    }
}
