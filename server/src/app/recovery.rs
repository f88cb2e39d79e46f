//! Recovery after a restart: rebuilds the fleet from what the store recovered.

use crate::fleet::guard::SafetyCounters;
use crate::fleet::law;
use crate::fleet::model::{FormationRequest, FormationView, MapView};
use crate::fleet::persist::{Persist, PersistError, grid_of, map_record, state_from_name};
use crate::fleet::runtime::Fleet;
use crate::fleet::telemetry::FormationState;
use crate::store::{FormationRecord, Recovered};
use crate::task::TaskId;

/// What [`recover`] put back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecoveryReport {
    /// Reserved routes restored.
    pub routes: usize,
    /// Formations restored (not ended).
    pub formations: usize,
    /// Tasks the store paused because they were running.
    pub paused_tasks: Vec<TaskId>,
    /// Formations of tasks the store had (task id → formation id), not ended.
    pub task_formations: Vec<(TaskId, u64)>,
    /// Formations that had ended (completed or aborted) before the restart, as stored: the
    /// fleet does not take them back (their robots and routes are free), the service lists
    /// them beside its own ([`crate::app::FleetService::with_history`]).
    pub ended_formations: Vec<FormationView>,
}

/// The view of a formation that ended before the restart, from its stored record: its
/// definition and final state; what only the running fleet knew (route length, progress
/// along it, elapsed time, the abort reason, safety counters) is not kept — progress reads
/// 1 for a completed formation and 0 for an aborted one.
pub fn ended_view(record: &FormationRecord) -> Option<FormationView> {
    let state = state_from_name(&record.state).filter(|s| s.is_terminal())?;
    let req: FormationRequest = serde_json::from_value(record.spec.clone()).ok()?;
    Some(FormationView {
        id: record.id,
        route_id: record.route_id.unwrap_or(req.route_id),
        state,
        members: req.members.iter().map(law::requested_member).collect(),
        links: req.links.clone().unwrap_or_default(),
        coupling: req.coupling.unwrap_or(law::DEFAULT_COUPLING),
        tolerances: req.tolerances.unwrap_or(law::DEFAULT_TOLERANCES),
        direction: req.direction.unwrap_or_default(),
        waypoint_index: 0,
        waypoint_count: 0,
        progress: if state == FormationState::Completed {
            1.0
        } else {
            0.0
        },
        elapsed_s: 0.0,
        reason: None,
        safety: SafetyCounters::default(),
        blocked: None,
        paused_for: None,
    })
}

/// Rebuilds the fleet from what the store recovered: the map in use (or stores the fleet's
/// map when the database is new), the reserved routes, and the formations that had not
/// ended (running ones come back paused). Tasks are restored by the task runner.
pub async fn recover(
    fleet: &Fleet,
    persist: &Persist,
    recovered: &Recovered,
) -> Result<RecoveryReport, PersistError> {
    let mut report = RecoveryReport {
        paused_tasks: recovered.paused_tasks.clone(),
        ..RecoveryReport::default()
    };
    match &recovered.map {
        Some(record) => {
            let grid = grid_of(record)?;
            fleet
                .replace_map(&MapView::from_grid(&grid))
                .map_err(|e| PersistError::Restore {
                    what: "the map".into(),
                    message: e.to_string(),
                })?;
        }
        None => {
            let record = map_record(&fleet.grid());
            persist.call(move |s| s.put_map(&record)).await?;
        }
    }
    let next_route = recovered.routes.iter().map(|r| r.id + 1).max().unwrap_or(1);
    let next_formation = recovered
        .formations
        .iter()
        .map(|f| f.id + 1)
        .max()
        .unwrap_or(1);
    fleet.reserve_ids(next_route, next_formation);
    for r in recovered.routes.iter().filter(|r| r.reserved) {
        fleet.restore_route(r.id, r.cells.clone(), r.waypoints_m.clone(), r.cost);
        report.routes += 1;
    }
    for f in &recovered.formations {
        let Some(state) = state_from_name(&f.state) else {
            continue;
        };
        if state.is_terminal() {
            report.ended_formations.extend(ended_view(f));
            continue;
        }
        let req: FormationRequest =
            serde_json::from_value(f.spec.clone()).map_err(|e| PersistError::Restore {
                what: format!("formation {}", f.id),
                message: e.to_string(),
            })?;
        let state = if state == FormationState::Running {
            FormationState::Paused
        } else {
            state
        };
        fleet
            .restore_formation(f.id, &req, state)
            .map_err(|e| PersistError::Restore {
                what: format!("formation {}", f.id),
                message: e.to_string(),
            })?;
        report.formations += 1;
        if let Some(t) = f.task_id {
            report.task_formations.push((t, f.id));
        }
    }
    fleet.reserve_ids(next_route, next_formation);
    Ok(report)
}
