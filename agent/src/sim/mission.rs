//! The MAVLink mission protocol of the simulated vehicle, free of I/O: upload (MISSION_COUNT,
//! then MISSION_REQUEST_INT for each item until MISSION_ACK), download (MISSION_REQUEST_LIST,
//! MISSION_COUNT, the items on MISSION_REQUEST_INT or the legacy MISSION_REQUEST), clear
//! (MISSION_CLEAR_ALL) and MISSION_SET_CURRENT. Items are kept as MISSION_ITEM_INT; a legacy
//! MISSION_ITEM (float coordinates) is converted on upload.
//!
//! Only the flight plan (MAV_MISSION_TYPE_MISSION) is stored: a geofence or rally upload is
//! refused with MAV_MISSION_UNSUPPORTED unless empty, and their download is an empty list, as
//! for a vehicle that has none. An upload whose next item does not come within
//! [`ITEM_TIMEOUT_S`] is asked again, [`ITEM_RETRIES`] times, then cancelled. Item 0 is stored
//! as sent: on ArduPilot it is home and is not flown ([`super::auto`]).

use mavlink::dialects::ardupilotmega::{self as mav, MavMissionResult, MavMissionType};

use crate::link::{Msg, Origin};

pub const ITEM_TIMEOUT_S: f64 = 1.5;
pub const ITEM_RETRIES: u32 = 5;
/// Most items a mission may hold (ArduPilot's storage holds a few hundred to a few thousand).
pub const MAX_ITEMS: u16 = 1000;

/// One stored mission item.
pub type Item = mav::MISSION_ITEM_INT_DATA;

/// Who a reply goes to: the peer's address and its (system, component).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Partner {
    pub origin: Origin,
    pub system: u8,
    pub component: u8,
}

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    partner: Partner,
    count: u16,
    items: Vec<Item>,
    asked_s: f64,
    retries: u32,
}

/// The stored mission and the protocol state.
#[derive(Debug, Clone, Default)]
pub struct Missions {
    items: Vec<Item>,
    upload: Option<Upload>,
    /// The last finished upload's sender and item count: a repeat of its last item (the final
    /// ACK was lost) is acknowledged again.
    finished: Option<(Partner, u16)>,
    /// Bumped on every accepted upload or clear, so the runner restarts.
    pub version: u64,
}

/// What a message asks of the mission runner besides the replies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    None,
    /// A new (or no) mission was stored.
    Replaced,
    /// MISSION_SET_CURRENT.
    SetCurrent(u16),
}

fn ack(to: &Partner, mission_type: MavMissionType, result: MavMissionResult) -> Msg {
    Msg::MISSION_ACK(mav::MISSION_ACK_DATA {
        target_system: to.system,
        target_component: to.component,
        mavtype: result,
        mission_type,
        ..Default::default()
    })
}

fn request(to: &Partner, seq: u16) -> Msg {
    Msg::MISSION_REQUEST_INT(mav::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.system,
        target_component: to.component,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

/// Whether a frame carries latitude/longitude (degE7 in MISSION_ITEM_INT).
fn is_global(frame: mav::MavFrame) -> bool {
    use mav::MavFrame as F;
    #[allow(deprecated)]
    let global = matches!(
        frame,
        F::MAV_FRAME_GLOBAL
            | F::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | F::MAV_FRAME_GLOBAL_INT
            | F::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | F::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | F::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    );
    global
}

/// A legacy MISSION_ITEM as a MISSION_ITEM_INT (degrees → degE7; local metres → m × 1e4).
#[allow(deprecated)]
pub fn item_of_float(m: &mav::MISSION_ITEM_DATA) -> Item {
    let scale = if is_global(m.frame) { 1e7 } else { 1e4 };
    Item {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: (f64::from(m.x) * scale).round() as i32,
        y: (f64::from(m.y) * scale).round() as i32,
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

/// A stored item as the legacy MISSION_ITEM (for a MISSION_REQUEST).
#[allow(deprecated)]
fn float_of_item(i: &Item) -> mav::MISSION_ITEM_DATA {
    let scale = if is_global(i.frame) { 1e-7 } else { 1e-4 };
    mav::MISSION_ITEM_DATA {
        param1: i.param1,
        param2: i.param2,
        param3: i.param3,
        param4: i.param4,
        x: (f64::from(i.x) * scale) as f32,
        y: (f64::from(i.y) * scale) as f32,
        z: i.z,
        seq: i.seq,
        command: i.command,
        target_system: i.target_system,
        target_component: i.target_component,
        frame: i.frame,
        current: i.current,
        autocontinue: i.autocontinue,
        mission_type: i.mission_type,
    }
}

impl Missions {
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// MISSION_COUNT from `from`: starts an upload (an empty one clears the mission).
    pub fn count(
        &mut self,
        from: Partner,
        count: u16,
        ty: MavMissionType,
        now_s: f64,
    ) -> (Vec<Msg>, Change) {
        if ty != MISSION {
            let result = if count == 0 {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_UNSUPPORTED
            };
            return (vec![ack(&from, ty, result)], Change::None);
        }
        if let Some(up) = &self.upload
            && (up.partner.system, up.partner.component) != (from.system, from.component)
        {
            // Another station is uploading: it keeps the transaction.
            return (
                vec![ack(&from, MISSION, MavMissionResult::MAV_MISSION_DENIED)],
                Change::None,
            );
        }
        if count > MAX_ITEMS {
            return (
                vec![ack(&from, MISSION, MavMissionResult::MAV_MISSION_NO_SPACE)],
                Change::None,
            );
        }
        self.finished = None;
        if count == 0 {
            self.upload = None;
            return (
                vec![ack(&from, MISSION, MavMissionResult::MAV_MISSION_ACCEPTED)],
                self.replace(vec![]),
            );
        }
        self.upload = Some(Upload {
            partner: from,
            count,
            items: Vec::with_capacity(usize::from(count)),
            asked_s: now_s,
            retries: 0,
        });
        (vec![request(&from, 0)], Change::None)
    }

    fn replace(&mut self, items: Vec<Item>) -> Change {
        self.items = items;
        self.version += 1;
        Change::Replaced
    }

    /// An uploaded item (MISSION_ITEM_INT, or a converted MISSION_ITEM).
    pub fn item(&mut self, from: Partner, item: Item, now_s: f64) -> (Vec<Msg>, Change) {
        if item.mission_type != MISSION {
            return (
                vec![ack(
                    &from,
                    item.mission_type,
                    MavMissionResult::MAV_MISSION_UNSUPPORTED,
                )],
                Change::None,
            );
        }
        let same = |p: &Partner| (p.system, p.component) == (from.system, from.component);
        let Some(up) = self.upload.as_mut().filter(|u| same(&u.partner)) else {
            let repeat = self
                .finished
                .is_some_and(|(p, n)| same(&p) && u32::from(item.seq) + 1 == u32::from(n));
            let result = if repeat {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_DENIED
            };
            return (vec![ack(&from, MISSION, result)], Change::None);
        };
        let expected = up.items.len() as u16;
        if item.seq != expected {
            // A repeat or a skip: ask again for the one we need.
            return (vec![request(&up.partner, expected)], Change::None);
        }
        up.items.push(item);
        up.asked_s = now_s;
        up.retries = 0;
        if up.items.len() < usize::from(up.count) {
            return (vec![request(&up.partner, expected + 1)], Change::None);
        }
        let Some(done) = self.upload.take() else {
            return (vec![], Change::None);
        };
        let reply = ack(
            &done.partner,
            MISSION,
            MavMissionResult::MAV_MISSION_ACCEPTED,
        );
        self.finished = Some((done.partner, done.count));
        (vec![reply], self.replace(done.items))
    }

    /// MISSION_REQUEST_LIST: the count of the stored list of that type.
    pub fn request_list(&self, from: Partner, ty: MavMissionType) -> Vec<Msg> {
        let count = if ty == MISSION {
            self.items.len() as u16
        } else {
            0
        };
        vec![Msg::MISSION_COUNT(mav::MISSION_COUNT_DATA {
            count,
            target_system: from.system,
            target_component: from.component,
            mission_type: ty,
            ..Default::default()
        })]
    }

    /// MISSION_REQUEST_INT (`int` true) or MISSION_REQUEST for item `seq`.
    #[allow(deprecated)]
    pub fn request_item(&self, from: Partner, seq: u16, ty: MavMissionType, int: bool) -> Vec<Msg> {
        let found = (ty == MISSION)
            .then(|| self.items.get(usize::from(seq)))
            .flatten();
        let Some(i) = found else {
            return vec![ack(
                &from,
                ty,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            )];
        };
        let mut i = i.clone();
        i.target_system = from.system;
        i.target_component = from.component;
        vec![if int {
            Msg::MISSION_ITEM_INT(i)
        } else {
            Msg::MISSION_ITEM(float_of_item(&i))
        }]
    }

    /// MISSION_CLEAR_ALL.
    pub fn clear(&mut self, from: Partner, ty: MavMissionType) -> (Vec<Msg>, Change) {
        let reply = vec![ack(&from, ty, MavMissionResult::MAV_MISSION_ACCEPTED)];
        if ty != MISSION && ty != MavMissionType::MAV_MISSION_TYPE_ALL {
            return (reply, Change::None);
        }
        self.upload = None;
        (reply, self.replace(vec![]))
    }

    /// MISSION_SET_CURRENT: accepted for an existing item.
    pub fn set_current(&self, seq: u16) -> Change {
        if usize::from(seq) < self.items.len() {
            Change::SetCurrent(seq)
        } else {
            Change::None
        }
    }

    /// The upload's timer at `now_s`: asks again for a late item, or gives up. Returns the
    /// replies with whom they go to.
    pub fn tick(&mut self, now_s: f64) -> Vec<(Partner, Msg)> {
        let Some(up) = &mut self.upload else {
            return vec![];
        };
        if now_s - up.asked_s < ITEM_TIMEOUT_S {
            return vec![];
        }
        if up.retries >= ITEM_RETRIES {
            let p = up.partner;
            self.upload = None;
            return vec![(
                p,
                ack(
                    &p,
                    MISSION,
                    MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                ),
            )];
        }
        up.retries += 1;
        up.asked_s = now_s;
        vec![(up.partner, request(&up.partner, up.items.len() as u16))]
    }

    /// Whether an upload is in progress, and with whom.
    pub fn uploading(&self) -> Option<Partner> {
        self.upload.as_ref().map(|u| u.partner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GCS: Partner = Partner {
        origin: None,
        system: 255,
        component: 190,
    };

    fn item(seq: u16) -> Item {
        Item {
            seq,
            x: 473_977_420 + i32::from(seq),
            y: 85_455_940,
            z: 250.0,
            command: mav::MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: mav::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ..Default::default()
        }
    }

    fn requested(m: &[Msg]) -> Option<u16> {
        match m {
            [Msg::MISSION_REQUEST_INT(r)] => Some(r.seq),
            _ => None,
        }
    }

    #[test]
    #[allow(deprecated)]
    fn upload_then_download_returns_the_same_items() {
        let mut m = Missions::default();
        let (r, _) = m.count(GCS, 3, MISSION, 0.0);
        assert_eq!(requested(&r), Some(0));
        let (r, _) = m.item(GCS, item(0), 0.1);
        assert_eq!(requested(&r), Some(1));
        // A repeat of item 0 is answered with the request for 1 again.
        let (r, _) = m.item(GCS, item(0), 0.1);
        assert_eq!(requested(&r), Some(1));
        m.item(GCS, item(1), 0.2);
        let (r, change) = m.item(GCS, item(2), 0.3);
        assert_eq!(change, Change::Replaced);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert!(
            matches!(&m.request_list(GCS, MISSION)[..], [Msg::MISSION_COUNT(c)] if c.count == 3)
        );
        for seq in 0..3 {
            let got = m.request_item(GCS, seq, MISSION, true);
            let [Msg::MISSION_ITEM_INT(i)] = &got[..] else {
                panic!("{got:?}")
            };
            assert_eq!(i.x, item(seq).x);
            assert_eq!((i.target_system, i.target_component), (255, 190));
        }
        // The legacy request gets the float form, degrees.
        let [Msg::MISSION_ITEM(f)] = &m.request_item(GCS, 1, MISSION, false)[..] else {
            panic!()
        };
        assert!((f64::from(f.x) - 47.397_742_1).abs() < 1e-5);
        // f32 degrees keep about 1e-6° (0.1 m): the legacy form loses the last digits.
        assert!((item_of_float(f).y - item(1).y).abs() <= 10);
        let r = m.request_item(GCS, 3, MISSION, true);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
        );
    }

    #[test]
    fn a_stalled_upload_is_asked_again_then_cancelled_and_fences_are_refused() {
        let mut m = Missions::default();
        m.count(GCS, 2, MISSION, 0.0);
        assert!(m.tick(1.0).is_empty());
        let mut t = 0.0;
        for k in 0..ITEM_RETRIES {
            t += ITEM_TIMEOUT_S;
            let r = m.tick(t);
            assert!(
                matches!(&r[..], [(_, Msg::MISSION_REQUEST_INT(q))] if q.seq == 0),
                "retry {k}"
            );
        }
        let r = m.tick(t + ITEM_TIMEOUT_S);
        assert!(
            matches!(&r[..], [(_, Msg::MISSION_ACK(a))] if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
        );
        assert!(m.uploading().is_none() && m.items().is_empty());
        let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
        let (r, _) = m.count(GCS, 4, fence, 0.0);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        assert!(matches!(&m.request_list(GCS, fence)[..], [Msg::MISSION_COUNT(c)] if c.count == 0));
        // An item without an upload is denied.
        let (r, _) = m.item(GCS, item(0), 0.0);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_DENIED)
        );
    }

    #[test]
    fn another_station_cannot_take_over_an_upload_and_a_lost_final_ack_is_repeated() {
        let other = Partner { system: 254, ..GCS };
        let denied = |r: &[Msg]| matches!(r, [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_DENIED);
        let mut m = Missions::default();
        let (r, _) = m.count(GCS, MAX_ITEMS + 1, MISSION, 0.0);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_NO_SPACE)
        );
        m.count(GCS, 2, MISSION, 0.0);
        m.item(GCS, item(0), 0.1);
        let (r, _) = m.count(other, 1, MISSION, 0.2);
        assert!(denied(&r));
        let (r, _) = m.item(other, item(1), 0.2);
        assert!(denied(&r));
        let (_, change) = m.item(GCS, item(1), 0.3);
        assert_eq!(change, Change::Replaced);
        assert_eq!(m.items().len(), 2);
        // The ACK was lost: the station sends its last item again and hears ACCEPTED again.
        let (r, change) = m.item(GCS, item(1), 1.9);
        assert!(
            matches!(&r[..], [Msg::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(change, Change::None);
        let (r, _) = m.item(other, item(1), 2.0);
        assert!(denied(&r), "only its sender hears the repeat");
    }
}
