//! Pure: MAVLink routing between the ground-station links, as ArduPilot routes between its
//! channels (libraries/GCS_MAVLink/MAVLink_routing.cpp, `check_and_forward`).
//!
//! Every admitted message teaches the (system id, component id) it came from on its link. A
//! message is then *processed locally* (handed to the vehicle) when it is broadcast or
//! addressed to us, and *forwarded* to every other link on which its target was seen (a
//! broadcast to every link on which anybody was seen; a heartbeat to every other link except
//! those its sender was seen on), never back to the link it came from. A message addressed to
//! another system never reaches the vehicle's logic, unless that system was never seen
//! anywhere (ArduPilot's rule 1e: nothing to forward it to, so it is ours to refuse).
//!
//! Beyond ArduPilot, so that one link's sender cannot harm another link's: each link has a
//! routing table of its own, bounded ([`MAX_ROUTES_PER_LINK`]; a sender on one link can
//! never crowd the routes of another out), and what is forwarded onto a link is bounded by a
//! byte budget ([`FORWARD_BYTES_PER_S`]), beyond which it is dropped and counted: a flood on one
//! link is not amplified onto the others (a 57600-baud radio among them).

use std::time::{Duration, Instant};

/// Routes kept per link (ArduPilot keeps 20 for all its channels, MAVLINK_MAX_ROUTES).
pub const MAX_ROUTES_PER_LINK: usize = 20;
/// A route not heard for this long is forgotten (ArduPilot never forgets; a station that left
/// must not keep its place in a full table for ever).
pub const ROUTE_TTL: Duration = Duration::from_secs(30);
/// Bytes forwarded onto one link per second, at most (the budget refills continuously up to
/// this much): about a third of a 57600-baud radio, far above what ground stations address to
/// each other.
pub const FORWARD_BYTES_PER_S: f64 = 2048.0;

/// What one message is: who sent it, whom it is for, and its size on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope {
    /// Sender's system id.
    pub system_id: u8,
    /// Sender's component id.
    pub component_id: u8,
    /// The message's `target_system` field, if it has one.
    pub target_system: Option<u8>,
    /// The message's `target_component` field, if it has one.
    pub target_component: Option<u8>,
    /// Whether it is a HEARTBEAT (forwarded to every other link, as ArduPilot's
    /// `handle_heartbeat` does, so that stations learn of each other).
    pub heartbeat: bool,
    /// Whether it is a message that is never forwarded (RADIO_STATUS: about one link only).
    pub link_local: bool,
    /// Frame length (bytes).
    pub len: usize,
}

/// What to do with one message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decision {
    /// Hand it to the vehicle.
    pub local: bool,
    /// Send the frame, unchanged, on these links (indices).
    pub forward: Vec<usize>,
    /// Links it should have gone to but whose forwarding budget was spent (dropped).
    pub over_budget: Vec<usize>,
}

#[derive(Debug, Clone, Copy)]
struct Route {
    system_id: u8,
    component_id: u8,
    heard: Instant,
}

/// One link's routes and forwarding budget.
#[derive(Debug)]
struct LinkRoutes {
    routes: Vec<Route>,
    budget: f64,
    refilled: Instant,
}

impl LinkRoutes {
    fn new(now: Instant) -> Self {
        Self {
            routes: Vec::new(),
            budget: FORWARD_BYTES_PER_S,
            refilled: now,
        }
    }

    fn learn(&mut self, system_id: u8, component_id: u8, now: Instant) {
        self.routes
            .retain(|r| now.duration_since(r.heard) < ROUTE_TTL);
        if let Some(r) = self
            .routes
            .iter_mut()
            .find(|r| r.system_id == system_id && r.component_id == component_id)
        {
            r.heard = now;
        } else if self.routes.len() < MAX_ROUTES_PER_LINK {
            self.routes.push(Route {
                system_id,
                component_id,
                heard: now,
            });
        }
    }

    fn live(&self, now: Instant) -> impl Iterator<Item = &Route> {
        self.routes
            .iter()
            .filter(move |r| now.duration_since(r.heard) < ROUTE_TTL)
    }

    fn has_system(&self, system_id: u8, now: Instant) -> bool {
        self.live(now).any(|r| r.system_id == system_id)
    }

    fn has(&self, system_id: u8, component_id: u8, now: Instant) -> bool {
        self.live(now)
            .any(|r| r.system_id == system_id && r.component_id == component_id)
    }

    fn spend(&mut self, len: usize, now: Instant) -> bool {
        let dt = now.duration_since(self.refilled).as_secs_f64();
        self.refilled = now;
        self.budget = (self.budget + dt * FORWARD_BYTES_PER_S).min(FORWARD_BYTES_PER_S);
        if self.budget >= len as f64 {
            self.budget -= len as f64;
            true
        } else {
            false
        }
    }
}

/// The routing state of the ground-station links of one vehicle.
#[derive(Debug)]
pub struct Router {
    system_id: u8,
    component_id: u8,
    links: Vec<LinkRoutes>,
}

impl Router {
    /// A router for `links` links, for the vehicle `system_id`/`component_id`.
    pub fn new(system_id: u8, component_id: u8, links: usize, now: Instant) -> Self {
        Self {
            system_id,
            component_id,
            links: (0..links).map(|_| LinkRoutes::new(now)).collect(),
        }
    }

    /// Learns the sender of `m`, admitted on link `from` at `now`, and decides where it goes
    /// (ArduPilot's `check_and_forward`).
    pub fn route(&mut self, from: usize, m: &Envelope, now: Instant) -> Decision {
        let ours = m.system_id == self.system_id && m.component_id == self.component_id;
        let mut d = Decision {
            local: true,
            forward: Vec::new(),
            over_budget: Vec::new(),
        };
        // Our own messages looped back (a misconfigured link) are not learnt nor forwarded.
        if ours || from >= self.links.len() {
            return d;
        }
        if m.system_id != 0 {
            self.links[from].learn(m.system_id, m.component_id, now);
        }
        if m.link_local {
            return d;
        }
        let mut targets: Vec<usize> = Vec::new();
        if m.heartbeat {
            targets
                .extend((0..self.links.len()).filter(|&i| {
                    i != from && !self.links[i].has(m.system_id, m.component_id, now)
                }));
        } else {
            let broadcast_system = matches!(m.target_system, None | Some(0));
            let broadcast_component = matches!(m.target_component, None | Some(0));
            let match_system = broadcast_system || m.target_system == Some(self.system_id);
            let match_component = match_system
                && (broadcast_component || m.target_component == Some(self.component_id));
            d.local = match_system && match_component;
            if d.local && !broadcast_system && !broadcast_component {
                return d;
            }
            for (i, link) in self.links.iter().enumerate() {
                if i == from {
                    continue;
                }
                let wanted = if broadcast_system {
                    link.live(now).next().is_some()
                } else {
                    let sys = m.target_system.unwrap_or(0);
                    match m.target_component {
                        Some(c) if c != 0 && match_system => link.has(sys, c, now),
                        _ => link.has_system(sys, now),
                    }
                };
                if wanted {
                    targets.push(i);
                }
            }
            if targets.is_empty() && match_system {
                d.local = true;
            }
        }
        for i in targets {
            if self.links[i].spend(m.len, now) {
                d.forward.push(i);
            } else {
                d.over_budget.push(i);
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Router {
        /// The links `system_id` was seen on.
        fn seen_on(&self, system_id: u8, now: Instant) -> Vec<usize> {
            (0..self.links.len())
                .filter(|&i| self.links[i].has_system(system_id, now))
                .collect()
        }
    }

    fn msg(sys: u8, comp: u8, target: Option<(u8, u8)>) -> Envelope {
        Envelope {
            system_id: sys,
            component_id: comp,
            target_system: target.map(|t| t.0),
            target_component: target.map(|t| t.1),
            heartbeat: false,
            link_local: false,
            len: 40,
        }
    }

    fn heartbeat(sys: u8, comp: u8) -> Envelope {
        Envelope {
            heartbeat: true,
            ..msg(sys, comp, None)
        }
    }

    #[test]
    fn a_message_for_another_station_goes_to_its_link_only_and_not_to_the_vehicle() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 3, t);
        r.route(0, &heartbeat(255, 190), t);
        r.route(1, &heartbeat(200, 191), t);
        let d = r.route(1, &msg(200, 191, Some((255, 190))), t);
        assert_eq!(d.forward, vec![0]);
        assert!(!d.local, "addressed to station 255, not the vehicle");
    }

    #[test]
    fn a_broadcast_goes_to_the_vehicle_and_every_other_link_with_a_station() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 3, t);
        r.route(0, &heartbeat(255, 190), t);
        r.route(1, &heartbeat(200, 191), t);
        let d = r.route(0, &msg(255, 190, Some((0, 0))), t);
        assert!(d.local);
        assert_eq!(
            d.forward,
            vec![1],
            "link 2 has seen nobody; never back to link 0"
        );
    }

    #[test]
    fn a_message_for_the_vehicle_is_never_forwarded() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        r.route(0, &heartbeat(255, 190), t);
        r.route(1, &heartbeat(200, 191), t);
        let d = r.route(0, &msg(255, 190, Some((1, 1))), t);
        assert!(d.local);
        assert!(d.forward.is_empty());
    }

    #[test]
    fn a_message_for_an_unseen_system_is_left_to_the_vehicle_to_refuse() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        let d = r.route(0, &msg(255, 190, Some((42, 1))), t);
        assert!(d.forward.is_empty());
        assert!(!d.local, "ArduPilot: not our system, not processed locally");
    }

    #[test]
    fn heartbeats_go_to_every_other_link_but_not_where_the_sender_is_seen() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 3, t);
        let d = r.route(0, &heartbeat(255, 190), t);
        assert_eq!(d.forward, vec![1, 2]);
        assert!(d.local);
        r.route(2, &heartbeat(255, 190), t);
        let d = r.route(0, &heartbeat(255, 190), t);
        assert_eq!(d.forward, vec![1]);
    }

    #[test]
    fn our_own_messages_looped_back_are_neither_learnt_nor_forwarded() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        r.route(1, &heartbeat(255, 190), t);
        let d = r.route(0, &heartbeat(1, 1), t);
        assert!(d.forward.is_empty());
        assert!(r.seen_on(1, t).is_empty());
    }

    #[test]
    fn a_flood_of_senders_on_one_link_never_crowds_out_another_links_routes() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        r.route(1, &heartbeat(255, 190), t);
        for sys in 2..=254 {
            r.route(0, &heartbeat(sys, 1), t);
        }
        assert_eq!(r.links[0].routes.len(), MAX_ROUTES_PER_LINK);
        assert_eq!(r.seen_on(255, t), vec![1]);
    }

    #[test]
    fn forwarding_onto_a_link_is_bounded_and_refills() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        r.route(0, &heartbeat(255, 190), t);
        r.route(1, &heartbeat(200, 191), t);
        let m = msg(255, 190, Some((200, 191)));
        let (mut sent, mut dropped) = (0, 0);
        for _ in 0..1000 {
            let d = r.route(0, &m, t);
            sent += d.forward.len();
            dropped += d.over_budget.len();
        }
        assert!(sent as f64 * 40.0 <= FORWARD_BYTES_PER_S);
        assert!(dropped > 900);
        let d = r.route(0, &m, t + Duration::from_secs(1));
        assert_eq!(d.forward, vec![1], "the budget refills");
    }

    #[test]
    fn silent_routes_expire() {
        let t = Instant::now();
        let mut r = Router::new(1, 1, 2, t);
        r.route(0, &heartbeat(255, 190), t);
        assert_eq!(r.seen_on(255, t), vec![0]);
        let later = t + ROUTE_TTL;
        assert!(r.seen_on(255, later).is_empty());
    }
}
