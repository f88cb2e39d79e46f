//! [`RunArchive`]: the recorded runs as the API reads them — summaries, CSV signals and
//! plots drawn on the map each run was driven on.

use crate::fleet::persist::{Persist, PersistError, grid_of};
use crate::fleet::runs::{PLOT_NAMES, RunError, RunSummary, render_plot};
use crate::fleet::runtime::Fleet;
use std::sync::Arc;

/// Why a run could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RunQueryError {
    /// No run has this id.
    #[error("run {0} not found")]
    NotFound(u64),
    /// The plot name is not one a run offers.
    #[error("no plot {file:?}; this run has: {}", PLOT_NAMES.map(|n| format!("{n}.png")).join(", "))]
    UnknownPlot {
        /// The file asked for (`{name}.png`).
        file: String,
    },
    /// The stored summary does not decode.
    #[error("run {0}'s stored summary does not decode")]
    BadSummary(u64),
    /// The map stored with the run does not load.
    #[error("run {id}'s stored map does not load: {source}")]
    BadMap {
        /// The run.
        id: u64,
        /// Why the map did not load.
        source: PersistError,
    },
    /// The store could not be read.
    #[error(transparent)]
    Persist(#[from] PersistError),
    /// The plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] RunError),
    /// The drawing task ended without an answer.
    #[error("{0}")]
    PlotTask(String),
}

/// Reads recorded runs from the store; cheap to clone.
#[derive(Clone)]
pub struct RunArchive {
    persist: Persist,
    fleet: Arc<Fleet>,
}

impl std::fmt::Debug for RunArchive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunArchive")
            .field("persist", &self.persist)
            .finish_non_exhaustive()
    }
}

impl RunArchive {
    /// The runs kept in `persist`; runs recorded before maps were kept with them are drawn on
    /// `fleet`'s current map.
    pub fn new(persist: Persist, fleet: Arc<Fleet>) -> Self {
        Self { persist, fleet }
    }

    /// Every run whose summary decodes, by id.
    pub async fn summaries(&self) -> Result<Vec<RunSummary>, RunQueryError> {
        let records = self.persist.call(|st| st.runs()).await?;
        Ok(records.iter().filter_map(RunSummary::from_record).collect())
    }

    /// One run's summary.
    pub async fn summary(&self, id: u64) -> Result<RunSummary, RunQueryError> {
        let id = storable(id)?;
        let record = self
            .persist
            .call(move |st| st.run(id))
            .await?
            .ok_or(RunQueryError::NotFound(id))?;
        RunSummary::from_record(&record).ok_or(RunQueryError::BadSummary(id))
    }

    /// One run's signals as CSV (what was flushed so far while recording).
    pub async fn csv(&self, id: u64) -> Result<String, RunQueryError> {
        let id = storable(id)?;
        self.persist
            .call(move |st| st.recording(id))
            .await?
            .ok_or(RunQueryError::NotFound(id))
    }

    /// Plot `file` (`{name}.png`, `name` one of [`PLOT_NAMES`]) of a run as PNG bytes, drawn
    /// off the async workers on the map the run was driven on.
    pub async fn plot(&self, id: u64, file: &str) -> Result<Vec<u8>, RunQueryError> {
        let name = file.strip_suffix(".png").unwrap_or("").to_string();
        if !PLOT_NAMES.contains(&name.as_str()) {
            return Err(RunQueryError::UnknownPlot { file: file.into() });
        }
        let summary = self.summary(id).await?;
        let csv = self
            .persist
            .call(move |st| st.recording(id))
            .await?
            .unwrap_or_default();
        let grid = match self.persist.call(move |st| st.run_map(id)).await? {
            Some(record) => {
                grid_of(&record).map_err(|source| RunQueryError::BadMap { id, source })?
            }
            None => self.fleet.grid(),
        };
        let png = tokio::task::spawn_blocking(move || render_plot(&name, &summary, &csv, &grid))
            .await
            .map_err(|e| RunQueryError::PlotTask(e.to_string()))??;
        Ok(png)
    }
}

/// Ids beyond SQLite's signed 64-bit range cannot name a stored run: not found, not a store
/// error.
fn storable(id: u64) -> Result<u64, RunQueryError> {
    if i64::try_from(id).is_ok() {
        Ok(id)
    } else {
        Err(RunQueryError::NotFound(id))
    }
}
