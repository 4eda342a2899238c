//! What a plant is built from: the setup in SI units, and the spec a plant
//! process receives (the configuration's tables as written).

use model::sensors::SensorGeometry;
use model::{Params, N_COILS};
use serde::{Deserialize, Serialize};

use crate::coil_drive::CoilDriveFile;
use crate::{Excitation, FaultFile, Plant, SensorNoiseFile};

/// Everything the plant is built from.
#[derive(Debug, Clone)]
pub struct PlantSetup {
    pub params: Params,
    pub geometry: SensorGeometry,
    pub noise: SensorNoiseFile,
    pub rate_hz: f64,
    pub substeps: u32,
    /// Ticks between the sensors a coil command is computed from and the
    /// tick it starts to act ([`MAX_COMPUTE_LATENCY_TICKS`] at most).
    pub compute_latency_ticks: u32,
    /// How the coil currents follow their commands: the exact lag, or the
    /// circuits of [`crate::coil_drive`].
    pub coil_drive: CoilDriveFile,
    pub excitation: Excitation,
    /// Initial relative pose of the platform (m, rad), at rest.
    pub initial_rel_pose: [f64; 6],
    /// Coil currents flowing at t = 0 (A): on the ground, the bias that
    /// carries the weight, so the run starts levitated rather than falling.
    pub initial_current_a: [f64; N_COILS],
    pub seed: u64,
    /// Sensor noise and bias on (quantisation and saturation always apply).
    pub noise_on: bool,
    /// Faults injected at chosen times (`crate::faults`).
    pub faults: Vec<FaultFile>,
}

/// What a plant process is built from: the configuration's tables as written
/// (mm, kg·mm²), not their SI form, so that every process derives the SI values
/// with the same code (`to_si`) and gets the same bits.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct PlantSpec {
    pub params: model::ParamsFile,
    pub sensor_geometry: model::sensors::SensorGeometryFile,
    pub noise: SensorNoiseFile,
    /// Control rate (Hz).
    pub rate_hz: f64,
    pub substeps: u32,
    /// Absent from recordings made before it existed: 0, the ideal loop.
    #[serde(default)]
    pub compute_latency_ticks: u32,
    /// `[plant.coil_drive]`; absent from recordings made before it existed:
    /// the lag.
    #[serde(default)]
    pub coil_drive: CoilDriveFile,
    pub excitation: Excitation,
    /// Initial relative pose of the platform (m, rad).
    pub initial_rel_pose: [f64; 6],
    /// Coil currents flowing at t = 0 (A).
    pub initial_current_a: [f64; N_COILS],
    pub seed: u64,
    pub noise_on: bool,
    /// `[[faults]]`; left out when there are none, so the specs (and their
    /// digests) of runs without faults are those made before faults existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultFile>,
}

impl PlantSpec {
    /// The setup in SI units.
    pub fn setup(&self) -> Result<PlantSetup, String> {
        Ok(PlantSetup {
            params: self.params.to_si().map_err(|e| e.to_string())?,
            geometry: self.sensor_geometry.to_si().map_err(|e| e.to_string())?,
            noise: self.noise.clone(),
            rate_hz: self.rate_hz,
            substeps: self.substeps,
            compute_latency_ticks: self.compute_latency_ticks,
            coil_drive: self.coil_drive.clone(),
            excitation: self.excitation.clone(),
            initial_rel_pose: self.initial_rel_pose,
            initial_current_a: self.initial_current_a,
            seed: self.seed,
            noise_on: self.noise_on,
            faults: self.faults.clone(),
        })
    }

    pub fn build(&self) -> Result<Plant, String> {
        Plant::new(self.setup()?).map_err(|e| e.to_string())
    }
}

/// Why a plant cannot be built from its setup.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("plant.substeps: must be between 1 and 1000, got {0}")]
    Substeps(u32),
    #[error("control rate: must be a finite number > 0 Hz, got {0}")]
    Rate(f64),
    #[error("plant.compute_latency_ticks: must be at most 64, got {0}")]
    Latency(u32),
    #[error("{0}")]
    Noise(#[from] crate::sensors::NoiseError),
    #[error("{0}")]
    Chain(#[from] crate::sensor_chain::ChainError),
    #[error("{0}")]
    Drive(#[from] crate::coil_drive::DriveError),
    #[error("{0}")]
    Fault(String),
}
