//! First-order Tustin sections and the band-limited integrators of the
//! absolute motion built from them.

/// First-order Tustin sections, the building blocks of the absolute integrators.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Section {
    a: f64,
    b: f64,
    pub(crate) y: f64,
    u_prev: f64,
}

impl Section {
    /// Leaky integrator 1/(s + ω).
    pub(crate) fn leaky(w: f64, dt: f64) -> Self {
        let den = 1.0 + 0.5 * w * dt;
        Section {
            a: (1.0 - 0.5 * w * dt) / den,
            b: 0.5 * dt / den,
            ..Default::default()
        }
    }
    #[inline]
    pub(crate) fn leaky_step(&mut self, u: f64) -> f64 {
        self.y = self.a * self.y + self.b * (u + self.u_prev);
        self.u_prev = u;
        self.y
    }
    /// High-pass s/(s + ω).
    fn highpass(w: f64, dt: f64) -> Self {
        let den = 1.0 + 0.5 * w * dt;
        Section {
            a: (1.0 - 0.5 * w * dt) / den,
            b: 1.0 / den,
            ..Default::default()
        }
    }
    #[inline]
    fn highpass_step(&mut self, u: f64) -> f64 {
        self.y = self.a * self.y + self.b * (u - self.u_prev);
        self.u_prev = u;
        self.y
    }
}

/// Absolute velocity `s/(s+ω)²·a` and displacement `s/(s+ω)³·a` of one DOF.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct AbsIntegrator {
    integrate_acc: Section,
    highpass: Section,
    integrate_vel: Section,
}

impl AbsIntegrator {
    pub(crate) fn new(w: f64, dt: f64) -> Self {
        AbsIntegrator {
            integrate_acc: Section::leaky(w, dt),
            highpass: Section::highpass(w, dt),
            integrate_vel: Section::leaky(w, dt),
        }
    }
    #[inline]
    pub(crate) fn step(&mut self, acc: f64) -> (f64, f64) {
        let v_leaky = self.integrate_acc.leaky_step(acc);
        let v = self.highpass.highpass_step(v_leaky);
        let x = self.integrate_vel.leaky_step(v);
        (v, x)
    }
}
