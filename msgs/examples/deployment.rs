//! `deployment`: a smoke test of the `gsg_msgs/srv/GetDeployment` service between two ros2-client
//! processes (tests/peers/service_smoke.sh runs both in a private network namespace).
//!
//! * `deployment server SECONDS`: node `/gsg/allocator` serving `/gsg/allocator/get_deployment` with
//!   fixed cells (defenders: drone_0..2, ranger_0..1 at (i, i + 1); attackers: attacker_0 at (9, 9);
//!   any other side: `ok = false`).
//! * `deployment client SECONDS`: node `/gsg/world` waits for the service, asks for both sides and
//!   for a bad side, checks the answers, and exits 0 if all three were as expected.
//!
//! Domain: `ROS_DOMAIN_ID` (default 0).

use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use gsg_msgs::ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};
use gsg_msgs::{Cell, GetDeployment, GetDeployment_Request, GetDeployment_Response, RosService, qos, topics};

fn expected(req: &GetDeployment_Request) -> GetDeployment_Response {
    match req.side {
        GetDeployment_Request::SIDE_DEFENDER => {
            let ids = ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1"];
            GetDeployment_Response {
                ok: true,
                message: String::new(),
                agent_ids: ids.iter().map(|s| s.to_string()).collect(),
                cells: (0..ids.len() as u16).map(|i| Cell { row: i, col: i + 1 }).collect(),
            }
        }
        GetDeployment_Request::SIDE_ATTACKER => GetDeployment_Response {
            ok: true,
            message: String::new(),
            agent_ids: vec!["attacker_0".into()],
            cells: vec![Cell { row: 9, col: 9 }],
        },
        side => GetDeployment_Response {
            ok: false,
            message: format!("unknown side {side}"),
            agent_ids: vec![],
            cells: vec![],
        },
    }
}

fn node(name: &str) -> Result<(Node, std::thread::JoinHandle<()>), String> {
    let domain: u16 = std::env::var("ROS_DOMAIN_ID").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let context =
        Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| format!("context: {e}"))?;
    let mut node = context
        .new_node(NodeName::new(topics::NAMESPACE, name).map_err(|e| format!("{e}"))?, NodeOptions::new())
        .map_err(|e| format!("node: {e}"))?;
    let spinner = node.spinner().map_err(|e| format!("spinner: {e}"))?;
    let thread = std::thread::spawn(move || {
        let _ = futures::executor::block_on(spinner.spin());
    });
    Ok((node, thread))
}

fn server(seconds: f64) -> Result<bool, String> {
    let (mut node, spin) = node("allocator")?;
    let server = node
        .create_server::<GetDeployment_Request, GetDeployment_Response>(
            gsg_msgs::SERVICE_MAPPING,
            &topics::name(topics::GET_DEPLOYMENT),
            &GetDeployment::service_type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| format!("server: {e}"))?;
    println!(
        "SERVER {} serving /gsg/{} ({})",
        node.fully_qualified_name(),
        topics::GET_DEPLOYMENT,
        GetDeployment::ROS_TYPE_NAME
    );
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut served = 0;
    while Instant::now() < end {
        match server.receive_request() {
            Ok(Some((id, req))) => {
                let resp = expected(&req);
                println!("SERVER request {req:?} -> {resp:?}");
                server.send_response(id, resp).map_err(|e| format!("send_response: {e:?}"))?;
                served += 1;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => println!("SERVER receive error {e:?}"),
        }
    }
    println!("SERVER served {served} requests");
    node.stop_spinner();
    drop(server);
    let _ = spin.join();
    Ok(served >= 3)
}

fn client(seconds: f64) -> Result<bool, String> {
    let (mut node, spin) = node("world")?;
    let client = node
        .create_client::<GetDeployment_Request, GetDeployment_Response>(
            gsg_msgs::SERVICE_MAPPING,
            &topics::name(topics::GET_DEPLOYMENT),
            &GetDeployment::service_type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| format!("client: {e}"))?;
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    // Requests sent before the server matched are lost (volatile), so wait for it first.
    let matched = std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel();
        let (client, node) = (&client, &node);
        s.spawn(move || {
            futures::executor::block_on(client.wait_for_service(node));
            let _ = tx.send(());
        });
        rx.recv_timeout(deadline.saturating_duration_since(Instant::now())).is_ok()
    });
    if !matched {
        println!("CLIENT no server matched");
        return Ok(false);
    }
    println!("CLIENT server matched");
    let mut all_ok = true;
    for side in [GetDeployment_Request::SIDE_DEFENDER, GetDeployment_Request::SIDE_ATTACKER, 7] {
        let req = GetDeployment_Request { side, episode: 3, seed: 11 };
        let id = client.send_request(req.clone()).map_err(|e| format!("send_request: {e:?}"))?;
        let resp = loop {
            match client.receive_response() {
                Ok(Some((rid, resp))) if rid == id => break Some(resp),
                Ok(Some(_)) => {}
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
                Ok(None) => break None,
                Err(e) => {
                    println!("CLIENT receive error {e:?}");
                    break None;
                }
            }
        };
        let ok = resp.as_ref() == Some(&expected(&req));
        all_ok &= ok;
        println!("CLIENT {req:?} -> {resp:?} ({})", if ok { "as expected" } else { "UNEXPECTED" });
    }
    node.stop_spinner();
    drop(client);
    let _ = spin.join();
    Ok(all_ok)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seconds = args.get(1).and_then(|s| s.parse::<f64>().ok()).unwrap_or(10.0);
    let result = match args.first().map(String::as_str) {
        Some("server") => server(seconds),
        Some("client") => client(seconds),
        _ => {
            eprintln!("usage: deployment server|client [SECONDS]");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("deployment error: {e}");
            ExitCode::FAILURE
        }
    }
}
