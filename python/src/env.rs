//! The environments Python steps: [`Env`] (one mission, for `ckmpilot.MissionEnv`) and
//! [`VecEnv`] (N of them stepped in Rust in one call with the GIL released, for
//! `ckmpilot.MissionVectorEnv`). Both are the trainer's environment: same reward, termination
//! (every payload in; with the automatic return the way home is charged, not flown) and
//! truncation (T_max), and a finished one of a `VecEnv` starts its next episode in the same step,
//! as gymnasium's `AutoresetMode.SAME_STEP`.

use nalgebra::Vector3;
use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::rngs::StdRng;
use std::sync::Arc;

use planner::channel::ChannelModel;
use planner::env::EnvError;
use planner::mission::ACTION_DIM;
use planner::vec_env::{LayoutSampler, VecStep};

use crate::errors::{runtime, value};
use crate::render::top_view_rgb;
use crate::settings::{self, Settings};

/// A stepping error as Python sees it: stepping a finished episode is a usage error.
fn step_err(e: EnvError) -> PyErr {
    match e {
        EnvError::Finished => PyRuntimeError::new_err(
            "the episode is over (terminated or truncated): call reset() before stepping again",
        ),
        other => runtime(other),
    }
}

/// `a` as an action: exactly ACTION_DIM finite numbers.
fn check_action(a: &[f64], what: &str) -> PyResult<[f64; ACTION_DIM]> {
    let arr: [f64; ACTION_DIM] = a.try_into().map_err(|_| {
        PyValueError::new_err(format!(
            "{what} has {} numbers, expected {ACTION_DIM} (speed, heading, pitch, tx_power in [-1, 1])",
            a.len()
        ))
    })?;
    if let Some(k) = arr.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what}[{k}] is {}: actions must be finite numbers in [-1, 1]",
            arr[k]
        )));
    }
    Ok(arr)
}

/// One mission environment.
#[pyclass(module = "ckmpilot._native")]
pub struct Env {
    settings: Settings,
    env: settings::Env,
    rng: StdRng,
    sampler: Box<LayoutSampler>,
    obs: Vec<f32>,
    /// The UAV's positions this episode, from the start (for the picture).
    track: Vec<Vector3<f64>>,
    started: bool,
}

impl std::fmt::Debug for Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Env")
            .field("settings", &self.settings)
            .finish()
    }
}

impl Env {
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let e = &self.env;
        let s = e.state();
        d.set_item("t_s", e.time_s())?;
        d.set_item(
            "pos_enu_m",
            PyArray1::from_slice(py, s.pos_enu_m.as_slice()),
        )?;
        d.set_item("speed_mps", s.speed_mps)?;
        d.set_item(
            "delivered_bits",
            PyArray1::from_slice(py, e.delivered_bits()),
        )?;
        d.set_item("associated", PyArray1::from_slice(py, e.associated()))?;
        d.set_item("gus_finished", e.gus_finished())?;
        d.set_item("n_gus", e.gus().len())?;
        d.set_item("obs_spec_version", e.spec().version)?;
        Ok(d)
    }
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (scenario=None, channel="a2g", ckm=None, layouts="random", seed=0, model_error_db=None, gus=None, target="nearest"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scenario: Option<&str>,
        channel: &str,
        ckm: Option<&str>,
        layouts: &str,
        seed: u64,
        model_error_db: Option<f64>,
        gus: Option<(usize, usize)>,
        target: &str,
    ) -> PyResult<Self> {
        let settings = Settings::new(scenario, channel, ckm, layouts, gus, model_error_db, target)?;
        let (env, rng) = settings.env(seed, settings.channel.clone())?;
        let dim = env.spec().dim();
        Ok(Env {
            sampler: settings.sampler(),
            settings,
            env,
            rng,
            obs: vec![0.0; dim],
            track: vec![],
            started: false,
        })
    }

    /// Starts an episode with the next layout of the stream (`seed`: a new stream first, as a
    /// new environment seeded so); (observation, info).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        if let Some(s) = seed {
            (self.env, self.rng) = self.settings.env(s, self.settings.channel.clone())?;
        }
        let layout = (self.sampler)(&mut self.rng);
        self.env.reset_planned(layout).map_err(value)?;
        self.started = true;
        self.track = vec![self.env.state().pos_enu_m];
        self.env.observe(&mut self.obs);
        Ok((PyArray1::from_slice(py, &self.obs), self.info(py)?))
    }

    /// One step of `dt` with `action` (4 numbers in [-1, 1]); (observation, reward, terminated,
    /// truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        if !self.started {
            return Err(PyRuntimeError::new_err(
                "call reset() before the first step",
            ));
        }
        let a = check_action(action.as_slice()?, "action")?;
        let tr = self.env.step(&a).map_err(step_err)?;
        self.track.push(self.env.state().pos_enu_m);
        self.env.observe(&mut self.obs);
        let info = self.info(py)?;
        info.set_item("fence_contact", tr.info.fence_contact)?;
        info.set_item("tx_power_dbm", tr.info.action.tx_power_dbm)?;
        info.set_item("is_success", tr.terminated)?;
        Ok((
            PyArray1::from_slice(py, &self.obs),
            tr.reward,
            tr.terminated,
            tr.truncated,
            info,
        ))
    }

    /// The top view (buildings, GUs green once served, the path so far, the start) as an RGB
    /// array of `height` × `width` × 3.
    #[pyo3(signature = (width=480, height=480))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
            return Err(PyValueError::new_err(format!(
                "render size {width} x {height}: expected 16 to 4096 pixels a side"
            )));
        }
        let rgb = top_view_rgb(
            &self.settings.world,
            self.env.gus(),
            self.env.delivered_bits(),
            &self.track,
            (width, height),
        )
        .map_err(PyRuntimeError::new_err)?;
        PyArray1::from_vec(py, rgb).reshape([height as usize, width as usize, 3])
    }

    /// Length of the observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.spec().dim()
    }

    /// Each observation feature's (low, high), as the space declares them.
    #[getter]
    fn obs_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.settings.obs_bounds()
    }

    /// The observation's column names, in order.
    #[getter]
    fn obs_names(&self) -> Vec<String> {
        self.env
            .spec()
            .layout()
            .into_iter()
            .map(|f| f.name)
            .collect()
    }

    #[getter]
    fn max_gus(&self) -> usize {
        self.env.spec().max_gus
    }

    #[getter]
    fn channel(&self) -> String {
        self.settings.channel.name().to_owned()
    }

    #[getter]
    fn scenario(&self) -> String {
        self.settings.world.scenario.name.clone()
    }

    /// The GUs of this episode, ENU m (n × 3).
    fn gus_enu_m<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .env
            .gus()
            .iter()
            .map(|g| g.as_slice().to_vec())
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The mission constants (dt, T_max, V_max, a_max, payload, ...), as the policy card records
    /// them.
    fn mission<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.env.params();
        let t = planner::policy_card::TrainedFor::of(
            p,
            self.settings.world.scenario.env.power_range_db,
        );
        let d = PyDict::new(py);
        for (k, v) in t.fields() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
}

/// N environments stepped together.
#[pyclass(module = "ckmpilot._native")]
pub struct VecEnv {
    settings: Settings,
    n: usize,
    venv: Option<planner::vec_env::VecEnv<Arc<dyn ChannelModel>>>,
    /// Environment k's planning channel (built once, kept over reseeds).
    channels: Vec<Arc<dyn ChannelModel>>,
    seed: u64,
    obs: Vec<f32>,
    out: VecStep,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("n", &self.n)
            .field("settings", &self.settings)
            .finish()
    }
}

type Batch<'py, T> = Bound<'py, PyArray2<T>>;

impl VecEnv {
    fn dim(&self) -> usize {
        planner::obs::ObsSpec::new(self.settings.world.scenario.env.max_gus).dim()
    }

    fn batch<'py>(&self, py: Python<'py>, v: &[f32]) -> PyResult<Batch<'py, f32>> {
        PyArray1::from_slice(py, v).reshape([self.n, self.dim()])
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (num_envs, scenario=None, channel="a2g", ckm=None, layouts="random", seed=0, model_error_db=None, gus=None, target="nearest"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        scenario: Option<&str>,
        channel: &str,
        ckm: Option<&str>,
        layouts: &str,
        seed: u64,
        model_error_db: Option<f64>,
        gus: Option<(usize, usize)>,
        target: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let settings = Settings::new(scenario, channel, ckm, layouts, gus, model_error_db, target)?;
        let channels = std::iter::once(Ok(settings.channel.clone()))
            .chain((1..num_envs).map(|_| settings.new_channel()))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(VecEnv {
            settings,
            n: num_envs,
            venv: None,
            channels,
            seed,
            obs: vec![],
            out: VecStep::default(),
        })
    }

    /// Starts an episode in every environment: with `seed`, environment k as a new environment
    /// seeded `seed + k` (gymnasium's convention); without, the next layout of each stream
    /// (the first reset uses the constructor's seed). The observations, `num_envs` × dim.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Batch<'py, f32>> {
        // A new stream on request, and on the first reset (from the constructor's seed).
        let reseed = seed.or(if self.venv.is_none() {
            Some(self.seed)
        } else {
            None
        });
        if let Some(s) = reseed {
            let pairs = (0..self.n)
                .map(|k| {
                    self.settings
                        .env(s.wrapping_add(k as u64), self.channels[k].clone())
                })
                .collect::<PyResult<Vec<_>>>()?;
            self.venv = Some(
                planner::vec_env::VecEnv::with_rngs(pairs, self.settings.sampler())
                    .map_err(value)?,
            );
        } else if let Some(v) = self.venv.as_mut() {
            v.reset_all().map_err(value)?;
        }
        let dim = self.dim();
        self.obs.resize(self.n * dim, 0.0);
        if let Some(v) = &self.venv {
            v.observe(&mut self.obs);
        }
        self.batch(py, &self.obs)
    }

    /// Steps every environment with its row of `actions` (`num_envs` × 4), the GIL released;
    /// (observations, rewards, terminated, truncated, final observations, info): a finished
    /// environment's row of observations is the first of its next episode, and its final
    /// observation the state it reached (zeros for the others). `info`: per environment
    /// `t_s` and `gus_finished` now, and `final_t_s` / `final_gus_finished` at the end of an
    /// episode that ended this step (0 for the others).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Batch<'py, f32>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Batch<'py, f32>,
        Bound<'py, PyDict>,
    )> {
        let shape = actions.shape().to_vec();
        if shape != [self.n, ACTION_DIM] {
            return Err(PyValueError::new_err(format!(
                "actions have shape {shape:?}, expected [{}, {ACTION_DIM}] (one row per environment)",
                self.n
            )));
        }
        let a = actions.as_slice()?.to_vec();
        for (k, row) in a.chunks(ACTION_DIM).enumerate() {
            check_action(row, &format!("actions[{k}]"))?;
        }
        let Some(venv) = self.venv.as_mut() else {
            return Err(PyRuntimeError::new_err(
                "call reset() before the first step",
            ));
        };
        let (obs, out) = (&mut self.obs, &mut self.out);
        py.detach(|| venv.step(&a, obs, out)).map_err(step_err)?;
        let info = self.info(py)?;
        let f = &self.out;
        info.set_item("final_t_s", PyArray1::from_slice(py, &f.final_time_s))?;
        let fin: Vec<u64> = f.final_gus_finished.iter().map(|&g| g as u64).collect();
        info.set_item("final_gus_finished", PyArray1::from_vec(py, fin))?;
        Ok((
            self.batch(py, &self.obs)?,
            PyArray1::from_slice(py, &f.rewards),
            PyArray1::from_slice(py, &f.terminated),
            PyArray1::from_slice(py, &f.truncated),
            self.batch(py, &f.final_obs)?,
            info,
        ))
    }

    /// Per environment, now: `t_s` and `gus_finished` (as `MissionEnv`'s info).
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let envs = self.venv.as_ref().map_or(&[][..], |v| v.envs());
        let t: Vec<f64> = envs.iter().map(|e| e.time_s()).collect();
        let g: Vec<u64> = envs.iter().map(|e| e.gus_finished() as u64).collect();
        d.set_item("t_s", PyArray1::from_vec(py, t))?;
        d.set_item("gus_finished", PyArray1::from_vec(py, g))?;
        Ok(d)
    }

    /// The observation's version (2: nearest-GU target, 3: tour, 4: home-last, 5: stops).
    #[getter]
    fn obs_spec_version(&self) -> u32 {
        self.settings.spec().version
    }

    /// Each observation feature's (low, high), as the space declares them.
    #[getter]
    fn obs_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.settings.obs_bounds()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.dim()
    }
}
