//! The simulated vehicle's parameters and the MAVLink parameter protocol over them
//! (PARAM_REQUEST_LIST, PARAM_REQUEST_READ by name or index, PARAM_SET answered with the new
//! PARAM_VALUE).
//!
//! The table is the flavour's parameter file in `sitl-configs/` (compiled in, so the simulator
//! carries exactly what the files say), then the parameters whose values the simulated airframe
//! itself sets — the speed and acceleration limits the agent reads ([`Flavour::limit_params`]),
//! the GUIDED / OFFBOARD timeouts, the system id and, for ArduPilot, the `SR0_` stream rates — which
//! replace the file's where both name one. Setting one of those changes the vehicle (and the
//! streams). Every value is reported as MAV_PARAM_TYPE_REAL32 (ArduPilot reports integer
//! parameters with their integer type; ground software reads both).

use super::telemetry::ARDUPILOT_GROUPS;
use super::vehicle::VehicleConfig;
use crate::flavour::Flavour;
use crate::link::Msg;
use crate::mavmsg;

/// The parameter files of `sitl-configs/`.
pub const ARDUPILOT_PARM: &str =
    include_str!("../../../sitl-configs/ardupilot/copter-ckmpilot.parm");
pub const PX4_PARAMS: &str = include_str!("../../../sitl-configs/px4/ckmpilot.params");

/// `NAME VALUE` lines (also `NAME,VALUE`, as MAVProxy writes them; `#` starts a comment) of a
/// parameter file. A line that does not parse is an error naming it.
pub fn parse_param_file(text: &str) -> Result<Vec<(String, f32)>, String> {
    let mut out = vec![];
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|p| !p.is_empty());
        let (Some(name), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(format!(
                "line {}: expected `NAME VALUE`, got {line:?}",
                k + 1
            ));
        };
        let value: f32 = value
            .parse()
            .map_err(|_| format!("line {}: {value:?} is not a number", k + 1))?;
        if name.len() > 16 {
            return Err(format!(
                "line {}: {name} is longer than 16 characters",
                k + 1
            ));
        }
        out.push((name.to_owned(), value));
    }
    Ok(out)
}

/// The parameter table, ordered by name (the index of a parameter is its place here).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamTable {
    entries: Vec<(String, f32)>,
}

/// What a PARAM_SET changed besides the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Effect {
    None,
    /// The vehicle's configuration changed.
    Vehicle,
    /// An ArduPilot stream group's rate changed: (MAV_DATA_STREAM id, Hz).
    StreamGroup(u8, f64),
    /// The vehicle does not take the value (a limit or timeout of 0 or less).
    Refused,
}

impl ParamTable {
    /// The table of a vehicle with `cfg` and MAVLink system id `system_id`.
    pub fn for_vehicle(cfg: &VehicleConfig, system_id: u8) -> Self {
        let file = match cfg.flavour {
            Flavour::Ardupilot => ARDUPILOT_PARM,
            Flavour::Px4 => PX4_PARAMS,
        };
        // The files are part of this repository and a test parses them; a bad line here is a
        // build-time mistake, so the table is then built without the file rather than panicking.
        let mut t = ParamTable { entries: vec![] };
        for (name, value) in parse_param_file(file).unwrap_or_default() {
            t.put(&name, value);
        }
        for (name, value) in own_values(cfg, system_id) {
            t.put(name, value);
        }
        t
    }

    fn put(&mut self, name: &str, value: f32) {
        match self.index_of(name) {
            Some(k) => self.entries[k].1 = value,
            None => {
                self.entries.push((name.to_owned(), value));
                self.entries.sort_by(|a, b| a.0.cmp(&b.0));
            }
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// (name, value) in index order.
    pub fn entries(&self) -> &[(String, f32)] {
        &self.entries
    }

    pub fn get(&self, name: &str) -> Option<f32> {
        self.index_of(name).map(|k| self.entries[k].1)
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|(n, _)| n == name)
    }

    fn value_msg(&self, k: usize) -> Msg {
        let (name, value) = &self.entries[k];
        mavmsg::param_value(name, *value, k as u16, self.entries.len() as u16)
    }

    /// PARAM_REQUEST_LIST: every PARAM_VALUE.
    pub fn list(&self) -> Vec<Msg> {
        (0..self.entries.len()).map(|k| self.value_msg(k)).collect()
    }

    /// PARAM_REQUEST_READ: by index when `index` ≥ 0, else by name; `None` for an unknown one
    /// (autopilots stay silent then).
    pub fn read(&self, index: i16, name: &str) -> Option<Msg> {
        let k = if index >= 0 {
            usize::try_from(index)
                .ok()
                .filter(|k| *k < self.entries.len())?
        } else {
            self.index_of(name)?
        };
        Some(self.value_msg(k))
    }

    /// PARAM_SET of a known parameter: the new PARAM_VALUE and what else it changes; `None` for
    /// an unknown name or a value that is not a number (ignored, as the autopilots do).
    pub fn set(
        &mut self,
        name: &str,
        value: f32,
        cfg: &mut VehicleConfig,
    ) -> Option<(Msg, Effect)> {
        let k = self.index_of(name)?;
        if !value.is_finite() {
            return None;
        }
        // A value the vehicle refuses (a limit of 0) is not taken: the reply keeps the old one.
        match apply(cfg, name, f64::from(value)) {
            Effect::Refused => Some((self.value_msg(k), Effect::None)),
            effect => {
                self.entries[k].1 = value;
                Some((self.value_msg(k), effect))
            }
        }
    }
}

/// The parameters the simulated airframe sets itself.
fn own_values(cfg: &VehicleConfig, system_id: u8) -> Vec<(&'static str, f32)> {
    let l = cfg.limits;
    let [(speed, ks), (accel, ka)] = cfg.flavour.limit_params();
    let mut v = vec![
        (speed, (l.v_max_mps / ks) as f32),
        (accel, (l.a_max_mps2 / ka) as f32),
    ];
    match cfg.flavour {
        Flavour::Ardupilot => {
            v.push(("GUID_TIMEOUT", cfg.guided_timeout_s as f32));
            v.push(("SYSID_THISMAV", f32::from(system_id)));
            v.extend(
                ARDUPILOT_GROUPS
                    .iter()
                    .map(|g| (g.param, g.default_hz as f32)),
            );
        }
        Flavour::Px4 => {
            v.push(("COM_OF_LOSS_T", cfg.offboard_loss_s as f32));
            v.push(("MAV_SYS_ID", f32::from(system_id)));
        }
    }
    v
}

/// What setting `name` to `value` does to the vehicle.
fn apply(cfg: &mut VehicleConfig, name: &str, value: f64) -> Effect {
    let [(speed, ks), (accel, ka)] = cfg.flavour.limit_params();
    let own = [speed, accel, "GUID_TIMEOUT", "COM_OF_LOSS_T"];
    if own.contains(&name) && value <= 0.0 {
        return Effect::Refused;
    }
    if name == speed {
        cfg.limits.v_max_mps = value * ks;
        return Effect::Vehicle;
    }
    if name == accel {
        cfg.limits.a_max_mps2 = value * ka;
        cfg.a_max_z_mps2 = cfg.a_max_z_mps2.min(cfg.limits.a_max_mps2);
        return Effect::Vehicle;
    }
    match (cfg.flavour, name) {
        (Flavour::Ardupilot, "GUID_TIMEOUT") => {
            cfg.guided_timeout_s = value;
            Effect::Vehicle
        }
        (Flavour::Px4, "COM_OF_LOSS_T") => {
            cfg.offboard_loss_s = value;
            Effect::Vehicle
        }
        (Flavour::Ardupilot, _) => ARDUPILOT_GROUPS
            .iter()
            .find(|g| g.param == name)
            .map_or(Effect::None, |g| {
                Effect::StreamGroup(g.stream_id, value.max(0.0))
            }),
        _ => Effect::None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::kinematics::KinematicLimits;

    fn cfg(f: Flavour) -> VehicleConfig {
        VehicleConfig::new(
            f,
            KinematicLimits {
                v_max_mps: 50.0,
                a_max_mps2: 10.0,
            },
            None,
        )
    }

    #[test]
    fn the_shipped_parameter_files_parse() {
        let ap = parse_param_file(ARDUPILOT_PARM).expect("ardupilot file");
        let px4 = parse_param_file(PX4_PARAMS).expect("px4 file");
        assert!(ap.iter().any(|(n, v)| n == "FENCE_ALT_MAX" && *v == 770.0));
        assert!(px4.iter().any(|(n, v)| n == "COM_OBL_RC_ACT" && *v == 0.0));
        assert!(parse_param_file("A 1 2").is_err());
        assert!(
            parse_param_file("A x")
                .expect_err("not a number")
                .contains("line 1")
        );
        assert_eq!(
            parse_param_file("A,1.5 # c\n\n").expect("parses"),
            [("A".into(), 1.5)]
        );
    }

    #[test]
    fn the_table_holds_the_file_and_the_airframe_limits() {
        let t = ParamTable::for_vehicle(&cfg(Flavour::Ardupilot), 1);
        for (name, value) in parse_param_file(ARDUPILOT_PARM).expect("parses") {
            let want = if name == "WPNAV_SPEED" {
                5000.0
            } else if name == "WPNAV_ACCEL" {
                1000.0
            } else {
                value
            };
            assert_eq!(t.get(&name), Some(want), "{name}");
        }
        assert_eq!(t.get("SR0_POSITION"), Some(3.0));
        let names: Vec<_> = t.entries().iter().map(|(n, _)| n.clone()).collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(names, sorted);
        assert_eq!(t.list().len(), t.len());
    }

    #[test]
    fn set_changes_the_vehicle_and_unknown_names_are_ignored() {
        let mut c = cfg(Flavour::Px4);
        let mut t = ParamTable::for_vehicle(&c, 1);
        let (m, e) = t.set("MPC_XY_VEL_MAX", 12.0, &mut c).expect("known");
        assert_eq!(e, Effect::Vehicle);
        assert_eq!(c.limits.v_max_mps, 12.0);
        let Msg::PARAM_VALUE(p) = m else {
            panic!("{m:?}")
        };
        assert_eq!(p.param_value, 12.0);
        assert!(t.set("NO_SUCH", 1.0, &mut c).is_none());
        // A limit of 0 is not taken: the reply keeps 12.
        let (m, e) = t.set("MPC_XY_VEL_MAX", 0.0, &mut c).expect("known");
        assert_eq!((e, c.limits.v_max_mps), (Effect::None, 12.0));
        assert!(matches!(m, Msg::PARAM_VALUE(p) if p.param_value == 12.0));
        assert!(t.set("MPC_XY_VEL_MAX", f32::NAN, &mut c).is_none());
        assert!(t.read(-1, "NO_SUCH").is_none());
        assert!(t.read(t.len() as i16, "").is_none());
        assert!(t.read(0, "").is_some());
        let mut a = cfg(Flavour::Ardupilot);
        let mut ta = ParamTable::for_vehicle(&a, 1);
        assert_eq!(
            ta.set("SR0_EXTRA1", 10.0, &mut a).map(|x| x.1),
            Some(Effect::StreamGroup(10, 10.0))
        );
    }
}
