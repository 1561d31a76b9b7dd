//! What happens to a recorded observation after the instrument has done its part: each set is
//! completed with the variometer and scalar values at its readings' own times, reduced by both
//! methods, judged by the quality checks and laid out as the store's records; stored raw
//! readings are reduced again by [`reprocess`].
//!
//! Nothing here talks to a device, so the offline data products (exports, plots, the import of
//! manual measurements) use it without linking any driver.

pub mod quality;
pub mod reprocess;
mod sets;

pub use sets::{
    ALGORITHM_VERSION, RECENT_DAYS, RecentScale, ReduceSettings, ReducedSet, SetError,
    completed_observation, recent_scale, recent_sets, reduce_observation, reduce_settings,
    result_row, scalar_baseline, scalar_from, variometer_orientation,
};
