//! The `allocator` node: serves `/gsg/allocator/get_deployment` (`gsg_msgs/srv/GetDeployment`).
//!
//! Each side's cells come from its source (`gsg_core::Deployments`): a planned
//! deployment file's fixed cells, an allocation policy (learned or LP), or, with neither,
//! `Allocation::uniform(game, seed, episode)` — the allocation `gsg simulate` uses. The
//! response's `message` says which.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use gsg_core::{Deployments, Game, Grid, Side};
use gsg_msgs::{GetDeployment, GetDeployment_Request as Req, GetDeployment_Response as Resp, RosService, qos, topics};

use crate::common::{RosNode, log, next_before, set_label, stopping, to_msg_cell};

pub struct AllocatorConfig {
    pub game: Arc<Game>,
    /// Where each side's cells come from.
    pub deployments: Deployments,
    /// How the service maps onto DDS topics (the clients' RMW decides: Fast DDS `enhanced`,
    /// Cyclone DDS `cyclone`).
    pub service_mapping: gsg_msgs::ServiceMappingName,
    /// The node's ROS parameters (read-only).
    pub params: crate::common::Params,
}

/// The answer to one request (also used by tests and the in-process twin).
pub fn answer(game: &Game, source: &Deployments, req: &Req) -> Resp {
    let g: Grid = game.grid();
    let side = match req.side {
        Req::SIDE_DEFENDER => Side::Defender,
        Req::SIDE_ATTACKER => Side::Attacker,
        s => {
            return Resp {
                ok: false,
                message: format!("unknown side {s} (0 defender, 1 attacker)"),
                agent_ids: vec![],
                cells: vec![],
            };
        }
    };
    let cells = source.sample(side, req.seed, req.episode);
    let ids: Vec<String> = match side {
        Side::Defender => game.defender_ids(),
        Side::Attacker => game.attacker_ids(),
    }
    .iter()
    .map(ToString::to_string)
    .collect();
    if cells.len() != ids.len() {
        return Resp {
            ok: false,
            message: format!("the allocation source gave {} cells for {} agents", cells.len(), ids.len()),
            agent_ids: vec![],
            cells: vec![],
        };
    }
    Resp {
        ok: true,
        message: source.describe(side),
        agent_ids: ids,
        cells: cells.iter().map(|&c| to_msg_cell(g, g.index(c))).collect(),
    }
}

pub fn run(cfg: AllocatorConfig) -> Result<()> {
    set_label("allocator");
    let source = &cfg.deployments;
    let mut rn = RosNode::start_with("allocator", cfg.params.clone())?;
    let server = rn
        .node
        .create_server::<Req, Resp>(
            cfg.service_mapping.mapping(),
            &topics::name(topics::GET_DEPLOYMENT),
            &GetDeployment::service_type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| anyhow!("service server /gsg/{}: {e}", topics::GET_DEPLOYMENT))?;
    log(&format!(
        "serving /gsg/{} ({}, {} service mapping); defender: {}; attacker: {}",
        topics::GET_DEPLOYMENT,
        GetDeployment::ROS_TYPE_NAME,
        cfg.service_mapping.name(),
        source.describe(Side::Defender),
        source.describe(Side::Attacker)
    ));
    let mut requests = server.receive_request_stream();
    while !stopping() {
        match next_before(&mut requests, Instant::now() + Duration::from_millis(100)) {
            Some(Ok((id, req))) => {
                let resp = answer(&cfg.game, source, &req);
                if !resp.ok {
                    log(&format!("request {req:?} refused: {}", resp.message));
                }
                if let Err(e) = server.send_response(id, resp) {
                    log(&format!("sending a response failed: {e:?}"));
                }
            }
            Some(Err(e)) => log(&format!("undecodable request: {e:?}")),
            None => {}
        }
    }
    drop(requests);
    drop(server);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fallback_serves_the_uniform_allocation_of_simulate() {
        let l = gsg_scenario::load("ms-10").unwrap();
        let g = l.game.grid();
        let a = gsg_core::Allocation::uniform(&l.game, 9, 4);
        let uniform = Deployments::uniform(&l.game);
        let d = answer(&l.game, &uniform, &Req { side: Req::SIDE_DEFENDER, episode: 4, seed: 9 });
        assert!(d.ok && d.message.contains("uniform"), "{d:?}");
        assert_eq!(d.agent_ids, ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1"]);
        let want: Vec<_> = a.drones.iter().chain(&a.rangers).map(|&c| to_msg_cell(g, g.index(c))).collect();
        assert_eq!(d.cells, want);
        let at = answer(&l.game, &uniform, &Req { side: Req::SIDE_ATTACKER, episode: 4, seed: 9 });
        assert_eq!(at.agent_ids, ["attacker_0", "attacker_1"]);
        assert_eq!(at.cells, a.attackers.iter().map(|&c| to_msg_cell(g, g.index(c))).collect::<Vec<_>>());
        let bad = answer(&l.game, &uniform, &Req { side: 7, episode: 0, seed: 0 });
        assert!(!bad.ok && bad.cells.is_empty() && bad.message.contains("unknown side 7"));
    }

    #[test]
    fn a_planned_side_is_served_as_written_and_the_other_stays_uniform() {
        let l = gsg_scenario::load("ms-10").unwrap();
        let g = l.game.grid();
        let mut d = Deployments::uniform(&l.game);
        let fixed = vec![gsg_core::Cell::new(0, 9), gsg_core::Cell::new(9, 0)];
        d.attacker = gsg_core::SideSource::Fixed(fixed.clone());
        for ep in 0..3 {
            let at = answer(&l.game, &d, &Req { side: Req::SIDE_ATTACKER, episode: ep, seed: 1 });
            assert!(at.ok && at.message.contains("planned deployment"), "{at:?}");
            assert_eq!(at.cells, fixed.iter().map(|&c| to_msg_cell(g, g.index(c))).collect::<Vec<_>>());
            let def = answer(&l.game, &d, &Req { side: Req::SIDE_DEFENDER, episode: ep, seed: 1 });
            assert!(def.ok && def.message.contains("uniform"), "{def:?}");
        }
    }
}
