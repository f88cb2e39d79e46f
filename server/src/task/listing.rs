//! Which tasks a listing shows (by state and robot; [`crate::paging`] pages them) and which
//! finished tasks are old enough to be pruned.

use crate::task::{RobotChoice, Task, TaskState};

/// What a listing keeps: every task when empty.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TaskFilter {
    /// Only tasks in one of these states (none: every state).
    pub states: Vec<TaskState>,
    /// Only tasks this robot drives or was asked for by id.
    pub robot: Option<u32>,
}

impl TaskFilter {
    /// Whether `task` passes: its state is one asked for, and the robot is among its
    /// assigned robots or the ids its spec names (a count task names none until planned).
    pub fn matches(&self, task: &Task) -> bool {
        let state = self.states.is_empty() || self.states.contains(&task.state);
        let robot = self.robot.is_none_or(|r| {
            task.robots.contains(&r)
                || matches!(&task.spec.robots, RobotChoice::Ids(ids) if ids.contains(&r))
        });
        state && robot
    }
}

/// Whether `task` may be pruned at `before_ms`: it has ended, at or before that time.
pub fn prunable(task: &Task, before_ms: u64) -> bool {
    task.state.is_terminal() && task.times.finished_ms.is_some_and(|f| f <= before_ms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Place, TaskEvent, TaskId, TaskSpec, Topology};

    fn task(id: TaskId, robots: RobotChoice, state: TaskState, finished: Option<u64>) -> Task {
        let spec = TaskSpec {
            from: Place::Station("start".into()),
            to: Place::Station("goal".into()),
            robots,
            topology: Topology::Unidirectional,
            offset_m: 0.25,
            return_trip: false,
            priority: 0,
        };
        let mut t = Task::new(id, spec, 0);
        t.state = state;
        t.times.finished_ms = finished;
        t
    }

    fn ids(tasks: &[Task], filter: &TaskFilter) -> Vec<TaskId> {
        tasks
            .iter()
            .filter(|t| filter.matches(t))
            .map(|t| t.id)
            .collect()
    }

    #[test]
    fn filters_by_state_and_by_a_robot_assigned_or_named() {
        let mut counted = task(2, RobotChoice::Count(2), TaskState::Running, None);
        counted.robots = vec![3, 4];
        let tasks = [
            task(1, RobotChoice::Ids(vec![4]), TaskState::Queued, None),
            counted,
            task(3, RobotChoice::Count(1), TaskState::Completed, Some(5)),
            task(4, RobotChoice::Ids(vec![1, 2]), TaskState::Failed, Some(6)),
        ];
        assert_eq!(ids(&tasks, &TaskFilter::default()), vec![1, 2, 3, 4]);
        let robot_4 = TaskFilter {
            robot: Some(4),
            ..TaskFilter::default()
        };
        assert_eq!(ids(&tasks, &robot_4), vec![1, 2]);
        let ended = TaskFilter {
            states: vec![TaskState::Completed, TaskState::Failed],
            robot: None,
        };
        assert_eq!(ids(&tasks, &ended), vec![3, 4]);
        let both = TaskFilter {
            states: vec![TaskState::Running],
            robot: Some(3),
        };
        assert_eq!(ids(&tasks, &both), vec![2]);
    }

    #[test]
    fn only_tasks_that_ended_long_enough_ago_are_prunable() {
        let mut t = task(1, RobotChoice::Count(1), TaskState::Queued, None);
        assert!(!prunable(&t, u64::MAX));
        t.apply(&TaskEvent::Cancel, 100).expect("cancel");
        assert!(prunable(&t, 100));
        assert!(!prunable(&t, 99));
    }
}
