//! The fleet runtime as the run recorder's source ([`RunSource`]): the recorder reads the
//! fleet through this trait, so `fleet::runs` does not import the runtime whose ticks feed it.

use crate::fleet::model::{FormationView, RouteView};
use crate::fleet::runs::{RunSink, RunSource};
use crate::fleet::runtime::Fleet;
use crate::fleet::telemetry::Event;
use crate::map::Grid;
use tokio::sync::broadcast;

impl RunSource for Fleet {
    fn set_run_sink(&self, sink: RunSink) {
        Fleet::set_run_sink(self, sink);
    }

    fn subscribe_events(&self) -> broadcast::Receiver<Event> {
        Fleet::subscribe_events(self)
    }

    fn grid(&self) -> Grid {
        Fleet::grid(self)
    }

    fn formation(&self, id: u64) -> Option<FormationView> {
        Fleet::formation(self, id).ok()
    }

    fn route(&self, id: u64) -> Option<RouteView> {
        Fleet::route(self, id).ok()
    }
}
