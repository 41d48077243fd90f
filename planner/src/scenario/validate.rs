//! Validation of a scenario: every field against its allowed range, the error naming the field,
//! the value, what is allowed and the file.

use super::{MAX_GUS, Scenario, ScenarioError, SiteSpec};

/// The largest area a scenario may cover, m a side (a memory bound: the site and its index grow
/// with the area).
pub const MAX_AREA_SIZE_M: f64 = 20_000.0;
/// The shortest planner step, s, and the most steps a mission may have (T_max / dt): bounds on
/// the run time of one mission.
pub const MIN_DT_S: f64 = 0.01;
pub const MAX_STEPS: f64 = 100_000.0;

impl Scenario {
    pub(super) fn invalid(
        &self,
        field: &'static str,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.source.clone(),
            field,
            value: value.to_string(),
            allowed: allowed.to_owned(),
        }
    }

    fn check(
        &self,
        field: &'static str,
        value: f64,
        ok: impl Fn(f64) -> bool,
        allowed: &str,
    ) -> Result<(), ScenarioError> {
        if value.is_finite() && ok(value) {
            Ok(())
        } else {
            Err(self.invalid(field, value, allowed))
        }
    }

    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let a = &self.area;
        self.check(
            "area.size_m",
            a.size_m,
            |v| v > 0.0 && v <= MAX_AREA_SIZE_M,
            &format!(
                "(0, {MAX_AREA_SIZE_M}] m (the site's buildings and index grow with the area: \
                 100 km a side took over 4 GB)"
            ),
        )?;
        self.check("area.h_min_m", a.h_min_m, |v| v > 0.0, "> 0 m")?;
        self.check(
            "area.h_max_m",
            a.h_max_m,
            |v| v > a.h_min_m,
            &format!("> area.h_min_m = {} m", a.h_min_m),
        )?;
        let u = &self.uav;
        let [x, y, z] = u.start_enu_m;
        let horiz = format!("[0, {}] m (inside the area)", a.size_m);
        self.check(
            "uav.start_enu_m[0]",
            x,
            |v| (0.0..=a.size_m).contains(&v),
            &horiz,
        )?;
        self.check(
            "uav.start_enu_m[1]",
            y,
            |v| (0.0..=a.size_m).contains(&v),
            &horiz,
        )?;
        self.check(
            "uav.start_enu_m[2]",
            z,
            |v| (a.h_min_m..=a.h_max_m).contains(&v),
            &format!(
                "[{}, {}] m (between area.h_min_m and area.h_max_m)",
                a.h_min_m, a.h_max_m
            ),
        )?;
        self.check(
            "uav.v_max_mps",
            u.v_max_mps,
            |v| v > 0.0 && v <= 200.0,
            "(0, 200] m/s",
        )?;
        self.check(
            "uav.a_max_mps2",
            u.a_max_mps2,
            |v| v > 0.0 && v <= 100.0,
            "(0, 100] m/s²",
        )?;
        let r = &self.radio;
        self.check(
            "radio.p_max_dbm",
            r.p_max_dbm,
            |v| (-30.0..=60.0).contains(&v),
            "[-30, 60] dBm",
        )?;
        self.check(
            "radio.p_min_dbm",
            r.p_min_dbm,
            |v| v < r.p_max_dbm && v > -200.0,
            &format!("(-200, radio.p_max_dbm = {}) dBm", r.p_max_dbm),
        )?;
        self.check(
            "radio.carrier_hz",
            r.carrier_hz,
            |v| (1e8..=1e11).contains(&v),
            "[1e8, 1e11] Hz",
        )?;
        self.check(
            "radio.bandwidth_hz",
            r.bandwidth_hz,
            |v| v > 0.0 && v <= 1e10,
            "(0, 1e10] Hz",
        )?;
        self.check(
            "radio.noise_figure_db",
            r.noise_figure_db,
            |v| (0.0..=30.0).contains(&v),
            "[0, 30] dB",
        )?;
        let m = &self.mission;
        self.check(
            "mission.payload_bits",
            m.payload_bits,
            |v| v > 0.0,
            "> 0 bits",
        )?;
        self.check(
            "mission.t_max_s",
            m.t_max_s,
            |v| v > 0.0 && v <= 86_400.0,
            "(0, 86400] s",
        )?;
        self.check(
            "mission.dt_s",
            m.dt_s,
            |v| v >= MIN_DT_S && v <= m.t_max_s && m.t_max_s / v <= MAX_STEPS,
            &format!(
                "[{MIN_DT_S}, mission.t_max_s = {}] s, and at most {MAX_STEPS} steps in T_max",
                m.t_max_s
            ),
        )?;
        let t = &self.channel.truth;
        let sigma = |v: f64| (0.0..=20.0).contains(&v);
        self.check(
            "channel.truth.eta_los_db",
            t.eta_los_db,
            |v| (0.0..=20.0).contains(&v),
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.los_shadow_sigma_db",
            t.los_shadow_sigma_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.nlos_shadow_sigma_db",
            t.nlos_shadow_sigma_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.measurement_noise_db",
            t.measurement_noise_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.decorrelation_gu_m",
            t.decorrelation_gu_m,
            |v| v > 0.0,
            "> 0 m",
        )?;
        self.check(
            "channel.truth.decorrelation_uav_m",
            t.decorrelation_uav_m,
            |v| v > 0.0,
            "> 0 m",
        )?;
        self.check(
            "channel.truth.diffraction_cap_db",
            t.diffraction_cap_db,
            |v| (6.0..=100.0).contains(&v),
            "[6, 100] dB",
        )?;
        if !(1..=4096).contains(&t.shadow_features) {
            return Err(self.invalid(
                "channel.truth.shadow_features",
                t.shadow_features,
                "1 to 4096",
            ));
        }
        if !(1..=5).contains(&t.deygout_depth) {
            return Err(self.invalid("channel.truth.deygout_depth", t.deygout_depth, "1 to 5"));
        }
        if let SiteSpec::Geojson {
            default_height_m,
            metres_per_level,
            ..
        } = &self.site
        {
            if let Some(h) = default_height_m {
                self.check(
                    "site.default_height_m",
                    *h,
                    |v| v > 0.0 && v < a.h_min_m,
                    "(0, area.h_min_m) m",
                )?;
            }
            self.check(
                "site.metres_per_level",
                *metres_per_level,
                |v| v > 0.0 && v <= 10.0,
                "(0, 10] m",
            )?;
        }
        let g = &self.gus;
        self.check(
            "gus.height_m",
            g.height_m,
            |v| v >= 0.0 && v < a.h_min_m,
            &format!("[0, area.h_min_m = {}) m", a.h_min_m),
        )?;
        match (&g.count, &g.positions_enu_m) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(
                    "gus",
                    "both `count` and `positions_enu_m`",
                    "give exactly one of them",
                ));
            }
            (None, None) => {
                return Err(self.invalid(
                    "gus",
                    "neither `count` nor `positions_enu_m`",
                    "give exactly one of them",
                ));
            }
            (Some(n), None) if !(1..=MAX_GUS).contains(n) => {
                return Err(self.invalid("gus.count", n, &format!("1 to {MAX_GUS}")));
            }
            (None, Some(p)) => {
                if !(1..=MAX_GUS).contains(&p.len()) {
                    return Err(self.invalid(
                        "gus.positions_enu_m",
                        format!("{} positions", p.len()),
                        &format!("1 to {MAX_GUS}"),
                    ));
                }
                for q in p {
                    if !q
                        .iter()
                        .all(|v| v.is_finite() && (0.0..=a.size_m).contains(v))
                    {
                        return Err(self.invalid("gus.positions_enu_m", format!("{q:?}"), &horiz));
                    }
                }
            }
            _ => {}
        }
        let e = &self.env;
        let n_gus = self
            .gus
            .positions_enu_m
            .as_ref()
            .map(Vec::len)
            .or(self.gus.count)
            .unwrap_or(0);
        if !(1..=MAX_GUS).contains(&e.max_gus) || n_gus > e.max_gus {
            return Err(self.invalid(
                "env.max_gus",
                e.max_gus,
                &format!("1 to {MAX_GUS}, and at least the {n_gus} GUs of the scenario"),
            ));
        }
        self.check(
            "env.return_radius_m",
            e.return_radius_m,
            |v| v > 0.0 && v <= a.size_m,
            "(0, area.size_m] m",
        )?;
        self.check(
            "env.power_range_db",
            e.power_range_db,
            |v| (0.0..=100.0).contains(&v),
            "[0, 100] dB",
        )?;
        let w = &e.reward;
        for (field, v) in [
            ("env.reward.time_per_s", w.time_per_s),
            ("env.reward.fence_contact", w.fence_contact),
            ("env.reward.data_per_payload", w.data_per_payload),
            ("env.reward.completion_bonus", w.completion_bonus),
            ("env.reward.timeout_penalty", w.timeout_penalty),
            ("env.reward.low_elevation_per_s", w.low_elevation_per_s),
            ("env.reward.shaping", w.shaping),
            ("env.reward.shaping_per_gu", w.shaping_per_gu),
        ] {
            self.check(
                field,
                v,
                |v| (0.0..=1e6).contains(&v),
                "[0, 1e6] (a finite weight)",
            )?;
        }
        self.check(
            "env.reward.gamma",
            e.reward.gamma,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        self.check(
            "env.reward.elevation_threshold_deg",
            e.reward.elevation_threshold_deg,
            |v| (0.0..=90.0).contains(&v),
            "[0, 90]°",
        )?;
        self.check(
            "geo.alt_m",
            self.geo.alt_m,
            |v| (-500.0..=10_000.0).contains(&v),
            "[-500, 10000] m",
        )?;
        self.check(
            "geo.lat_deg",
            self.geo.lat_deg,
            |v| (-90.0..=90.0).contains(&v),
            "[-90, 90]°",
        )?;
        self.check(
            "geo.lon_deg",
            self.geo.lon_deg,
            |v| (-180.0..=180.0).contains(&v),
            "[-180, 180]°",
        )?;
        Ok(())
    }
}
