//! # maglev-plots — the figures an engineer would rather look at than read
//!
//! PNG plots drawn with `plotters` ([`chart`]: grids of panels, log-log and
//! Bode axes, an embedded font), the plots of one run ([`runs`]: the paper's
//! time histories and spectra, the ⅓-octave residual) and the
//! transmissibility curve ([`transmissibility`]).
//!
//! What it must never do: compute a measure (that is `maglev_analysis`; a plot
//! draws what the analysis measured), or fail a whole run over bad data in
//! one plot.

pub mod chart;
pub mod runs;
pub mod stability;
pub mod transmissibility;

pub use chart::{bode_png, grid_png, grid_png_loglog, grid_png_logx, Line, Panel};
pub use runs::{write_run_plots, write_third_octave_plot};
pub use stability::write_loop_plot;
pub use transmissibility::write_trans_plot;
