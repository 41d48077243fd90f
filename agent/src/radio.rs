//! The payload radio: the transmit power the planner chose goes here, and the bits each GU
//! acknowledged come back from here.
//!
//! [`ChannelRadio`] is the simulated radio: it decides association and delivery with a channel
//! model at the UAV's measured position, by the same rule as the training environment
//! ([`planner::mission::deliver_step`]). In the simulator and the demo that channel is the scenario's
//! site-specific ground truth; on a real flight without a radio integration it is an estimate
//! (the planning channel), and the flight report says which it was.

use std::sync::Arc;

use nalgebra::Vector3;

use planner::channel::ChannelModel;
use planner::mission::{MissionParams, deliver_step};

use crate::controller::DeliveryReport;

/// A payload radio.
pub trait Radio: Send {
    fn name(&self) -> &str;
    /// The transmit power from now on, dBm.
    fn set_tx_power(&mut self, tx_power_dbm: f64);
    /// Bits each GU acknowledged over the last `dt_s` seconds, the UAV now at `pos_enu_m`;
    /// `delivered_bits` is what each had before.
    fn deliver(
        &mut self,
        pos_enu_m: &Vector3<f64>,
        dt_s: f64,
        delivered_bits: &[f64],
    ) -> DeliveryReport;
}

/// Delivery decided by a channel model (see the module doc).
pub struct ChannelRadio {
    channel: Arc<dyn ChannelModel>,
    params: MissionParams,
    gus: Vec<Vector3<f64>>,
    tx_power_dbm: f64,
    loss_db: Vec<f64>,
    name: String,
}

impl std::fmt::Debug for ChannelRadio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChannelRadio")
            .field("name", &self.name)
            .field("tx_power_dbm", &self.tx_power_dbm)
            .finish_non_exhaustive()
    }
}

impl ChannelRadio {
    pub fn new(
        channel: Arc<dyn ChannelModel>,
        params: MissionParams,
        gus: Vec<Vector3<f64>>,
    ) -> Self {
        let name = format!("simulated radio ({} decides delivery)", channel.name());
        ChannelRadio {
            loss_db: vec![0.0; gus.len()],
            tx_power_dbm: params.p_max_dbm,
            channel,
            params,
            gus,
            name,
        }
    }
}

impl Radio for ChannelRadio {
    fn name(&self) -> &str {
        &self.name
    }

    fn set_tx_power(&mut self, tx_power_dbm: f64) {
        if (tx_power_dbm - self.tx_power_dbm).abs() > 0.5 {
            tracing::debug!(tx_power_dbm, "radio: transmit power");
        }
        self.tx_power_dbm = tx_power_dbm;
    }

    fn deliver(
        &mut self,
        pos_enu_m: &Vector3<f64>,
        dt_s: f64,
        delivered_bits: &[f64],
    ) -> DeliveryReport {
        self.channel
            .loss_db_batch(pos_enu_m, &self.gus, &mut self.loss_db);
        let p = MissionParams {
            dt_s: dt_s.max(0.0),
            ..self.params.clone()
        };
        let (associated, bits) = deliver_step(&p, self.tx_power_dbm, &self.loss_db, delivered_bits);
        DeliveryReport {
            delivered_bits: bits,
            associated,
        }
    }
}
