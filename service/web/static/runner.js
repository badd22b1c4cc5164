/* The session runner: the current trial's buttons, live robot status (SSE), tablet pairing. */
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const root = document.getElementById("runner");
  if (!root) return;
  const { participant, study, session, robot, link } = root.dataset;
  const $ = (id) => document.getElementById(id);
  const ENABLED = {
    arm: ["scheduled"],
    start: ["armed"],
    stop: link === "on" ? ["running"] : [],
    complete: ["running"],
    abort: ["armed", "running"],
  };
  /* Arm and Start make the robot act: off while the runtime reports its e-stop latched. */
  const HELD_BY_ESTOP = ["arm", "start"];
  let view = null;
  let viewsAsked = 0; // views are fetched from several places at once: the newest asked wins
  let viewShown = 0;
  let busy = false;
  let lastSeen = "";
  let safety = null;
  let partnerFor = null; // the trial the partner choice was made for: never carried over

  const currentTrial = () => (view ? view.trials.find((t) => t.id === view.current) : null);

  function showMessage(text) {
    $("trial-message").textContent = text || "";
    $("trial-message").hidden = !text;
  }

  /* What the runtime reported about the drive (its trial-ended telemetry). */
  function driveText(trial) {
    const t = trial.telemetry;
    if (!t) return "";
    const parts = [];
    if (t.duration_s !== undefined) parts.push(`${t.duration_s.toFixed(1)} s`);
    if (t.path_length_m !== undefined) parts.push(`${t.path_length_m.toFixed(2)} m driven`);
    if (t.nearest_obstacle_m !== undefined && t.nearest_obstacle_m !== null) {
      parts.push(`nearest obstacle ${t.nearest_obstacle_m.toFixed(2)} m`);
    }
    if (t.safety_stops !== undefined) parts.push(`${t.safety_stops} safety stops`);
    const end = trial.end_reason ? ` (${trial.end_reason})` : "";
    return ` Robot${end}: ${parts.join(", ")}.`;
  }

  function ackText(trial) {
    if (trial.state === "awaiting_response") {
      return (
        (view.tablet_paired
          ? "Waiting for the participant's answers on the tablet…"
          : "Waiting for the participant's answers: pair a tablet to collect them.") +
        driveText(trial)
      );
    }
    if (!trial.armed) return "";
    if (!trial.ack) {
      return "Armed without a robot link: the robot was not switched (the service has no zenoh config).";
    }
    const parts = [`Runtime confirmed: ${trial.ack.active} is active`];
    if (trial.ack.checkpoint) parts.push(`checkpoint ${trial.ack.checkpoint}…`);
    // switched_at is epoch seconds (the runtime's clock); Date takes milliseconds
    if (trial.ack.switched_at) parts.push(`at ${navstudy.clock(new Date(trial.ack.switched_at * 1000))}`);
    return parts.join(", ") + ".";
  }

  function renderCard() {
    if (!view) return;
    const trial = currentTrial();
    const aborted = view.aborted ? `, ${view.aborted} aborted and not run again` : "";
    $("progress").textContent = `${view.done} of ${view.total} trials done${aborted}`;
    const buttons = root.querySelectorAll("button[data-action]");
    const moving = safety?.state === "moving";
    $("robot-moving").hidden = !moving;
    $("trial-card").classList.toggle("moving", moving);
    renderRerunOffer();
    if (!trial) {
      $("trial-heading").textContent = "All trials are done";
      $("trial-state").textContent = "Finished";
      $("trial-state").dataset.state = "responded";
      $("trial-instruction").textContent = "Thank the participant and end the session.";
      buttons.forEach((b) => (b.disabled = true));
      $("trial-ack").textContent = "";
      $("trial-blocked").hidden = true;
      $("partner-row").hidden = true;
      $("partner-fact").hidden = true;
      return;
    }
    $("trial-heading").textContent = `Trial ${trial.position} of ${view.trials.length}`;
    $("trial-state").textContent = trial.state_label;
    $("trial-state").dataset.state = trial.state;
    $("trial-scenario").textContent = trial.scenario;
    $("trial-approach").textContent = trial.approach;
    $("trial-condition").textContent = trial.condition;
    $("trial-repetition").textContent = trial.repetition;
    $("trial-instruction").textContent = trial.instruction;
    if (partnerFor !== trial.id) {
      $("partner").value = "";
      partnerFor = trial.id;
    }
    $("partner-row").hidden = !(trial.persons === 2 && trial.state === "scheduled");
    $("partner-fact").hidden = !trial.partner;
    $("trial-partner").textContent = trial.partner || "–";
    const latched = safety?.state === "estop";
    buttons.forEach((b) => {
      const held = latched && HELD_BY_ESTOP.includes(b.dataset.action);
      b.disabled = busy || held || !ENABLED[b.dataset.action].includes(trial.state);
    });
    const blocked = latched && ["scheduled", "armed"].includes(trial.state);
    $("trial-blocked").hidden = !blocked;
    $("trial-blocked").textContent = blocked
      ? "Arm and Start are off: the e-stop is latched. Release it in the red banner once the way is clear."
      : "";
    $("trial-ack").textContent = ackText(trial);
  }

  /* The latest aborted trial that was not run again, before the current one: offer a re-run. */
  function abortedToOffer() {
    const current = currentTrial();
    const before = view.trials.filter((t) => t.may_rerun && (!current || t.position < current.position));
    return before.length ? before[before.length - 1] : null;
  }

  function renderRerunOffer() {
    const trial = abortedToOffer();
    $("rerun-offer").hidden = !trial;
    if (!trial) return;
    $("rerun-offer").dataset.trial = trial.id;
    const why = trial.end_reason || trial.abort_reason;
    $("rerun-text").textContent =
      `Trial ${trial.position} was aborted (${why}). Run it again with the same conditions?`;
  }

  async function rerun(trialId, when) {
    showMessage("");
    try {
      await navstudy.api("POST", `/api/trials/${trialId}/rerun`, { when });
    } catch (error) {
      showMessage(error.message);
    }
    await refresh();
  }

  root.querySelectorAll("button[data-rerun]").forEach((button) => {
    button.addEventListener("click", () => rerun(Number($("rerun-offer").dataset.trial), button.dataset.rerun));
  });

  function renderSchedule() {
    const body = $("schedule");
    body.replaceChildren(
      ...view.trials.map((t) => {
        const row = document.createElement("tr");
        if (t.id === view.current) row.className = "current";
        for (const value of [t.position, t.scenario, t.approach, t.condition, t.repetition]) {
          const cell = document.createElement("td");
          cell.textContent = value;
          row.append(cell);
        }
        const state = document.createElement("td");
        const badge = document.createElement("span");
        badge.className = "state";
        badge.dataset.state = t.state;
        badge.textContent = t.state_label;
        if (t.abort_reason) badge.title = t.abort_reason;
        state.append(badge);
        if (t.replaced_by) {
          const note = document.createElement("span");
          note.className = "muted small-text";
          note.textContent = " run again";
          state.append(note);
        }
        if (t.state === "aborted") state.append(ratingButton(t));
        row.append(state);
        return row;
      }),
    );
  }

  /* An aborted trial can still be rated: the participant walked, and what they felt counts. */
  function ratingButton(trial) {
    const button = document.createElement("button");
    button.type = "button";
    button.className = "small";
    button.textContent = "Ask for rating";
    button.setAttribute("aria-label", `Ask for the rating of trial ${trial.position}`);
    button.addEventListener("click", async () => {
      button.disabled = true;
      try {
        await navstudy.api("POST", `/api/trials/${trial.id}/request-response`);
      } catch (error) {
        showMessage(error.message);
      }
      await refresh();
    });
    return button;
  }

  function renderTablet() {
    $("tablet-status").textContent = view.tablet_paired
      ? "Paired: the tablet shows each questionnaire when its trial is done."
      : "No tablet paired with this session.";
    $("pair-button").textContent = view.tablet_paired ? "Pair another tablet" : "Pair a tablet";
  }

  /* The schedule and the current trial, fetched again after an action, a change the robot
     reports, or a pairing; an answer older than the one shown (a slow fetch overtaken by a later
     one) is dropped, so the card never goes back to a trial's earlier state. */
  async function refresh() {
    const asked = ++viewsAsked;
    let next;
    try {
      next = await navstudy.api("GET", `/web/participants/${participant}/runner`);
    } catch (error) {
      if (asked >= viewShown) showMessage(error.message);
      return;
    }
    if (asked < viewShown) return;
    viewShown = asked;
    view = next;
    renderCard();
    renderSchedule();
    renderTablet();
  }

  async function act(action) {
    const trial = currentTrial();
    if (!trial) return;
    showMessage("");
    const path = `/api/trials/${trial.id}`;
    if (action === "abort" && !$("abort-reason").value.trim()) {
      showMessage("Type the reason for aborting in the box, then press Abort trial again.");
      $("abort-reason").focus();
      return;
    }
    busy = true;
    renderCard();
    try {
      if (action === "arm") {
        const body = { session_id: Number(session) };
        if (trial.persons === 2 && $("partner").value) body.partner = $("partner").value;
        await navstudy.api("POST", `${path}/arm`, body);
      } else if (action === "abort") {
        await navstudy.api("POST", `${path}/abort`, { reason: $("abort-reason").value.trim() });
        $("abort-reason").value = "";
      } else if (action === "complete") {
        await complete(trial, path);
      } else {
        await navstudy.api("POST", `${path}/${action}`);
      }
    } catch (error) {
      showMessage(error.message);
    } finally {
      busy = false;
      await refresh();
    }
  }

  /* Complete: the service stops the robot and closes the trial. The runtime's trial-ended event
     may have closed it first; a 409 then only means the work is already done. */
  async function complete(trial, path) {
    try {
      await navstudy.api("POST", `${path}/complete`);
    } catch (error) {
      const now = await navstudy.api("GET", `/web/participants/${participant}/runner`);
      const state = now.trials.find((t) => t.id === trial.id).state;
      if (error.status !== 409 || !["awaiting_response", "responded"].includes(state)) throw error;
    }
  }

  root.querySelectorAll("button[data-action]").forEach((button) => {
    button.addEventListener("click", () => act(button.dataset.action));
  });

  function fmt(value, unit) {
    return value === null || value === undefined ? "–" : `${Number(value).toFixed(2)} ${unit}`;
  }

  function renderRobot(status) {
    const alive = status.alive;
    $("robot-dot").className = `dot ${status.link === "disabled" ? "off" : alive ? "on" : "down"}`;
    $("robot-alive").textContent =
      status.link === "disabled"
        ? "Robot link disabled (no zenoh config): trials run without the robot."
        : alive
          ? "Runtime alive"
          : "Runtime not reachable: start it on the robot, or check the network.";
    $("robot-state").textContent = status.state_label || "–";
    $("robot-active").textContent = status.active || "–";
    $("robot-obstacle").textContent = fmt(status.nearest_obstacle_m, "m");
    $("robot-stops").textContent = status.safety_stops ?? "–";
    const seen = JSON.stringify([status.event, status.trials_version]);
    if (status.event_text) $("robot-event").textContent = `Last event: ${status.event_text}`;
    if (seen !== lastSeen) {
      lastSeen = seen; // a trial changed (tablet answered, runtime ended it): fetch the schedule
      refresh();
    }
  }

  const events = new EventSource(`/web/studies/${study}/robot-events`);
  events.onmessage = (message) => renderRobot(JSON.parse(message.data));
  events.onerror = () => {
    $("robot-alive").textContent = "Lost the connection to the service; reconnecting…";
    $("robot-dot").className = "dot down";
  };

  let pairingPoll = null;
  $("pair-button").addEventListener("click", async () => {
    try {
      const pairing = await navstudy.api("POST", `/api/sessions/${session}/pairing`);
      $("pair-code").textContent = pairing.code;
      const expires = new Date(pairing.code_expires_at);
      $("pair-expires").textContent = `valid until ${navstudy.clock(expires)}`;
      $("pair-url").textContent = pairing.url.split("#")[0];
      $("pair-qr").innerHTML = pairing.qr_svg; // generated by the service, not user input
      $("pairing").hidden = false;
      await refresh();
      clearInterval(pairingPoll);
      pairingPoll = setInterval(async () => {
        const state = await navstudy.api("GET", `/api/sessions/${session}/pairing`);
        if (state.paired) {
          clearInterval(pairingPoll);
          $("pairing").hidden = true;
          await refresh();
        }
      }, 1500);
    } catch (error) {
      showMessage(error.message);
    }
  });

  $("end-session").addEventListener("click", async () => {
    if (!window.confirm("End this session? The tablet is unpaired.")) return;
    try {
      await navstudy.api("POST", `/api/sessions/${session}/end`);
      window.location.reload();
    } catch (error) {
      showMessage(error.message);
    }
  });

  navstudy.onSafety((next) => {
    safety = next;
    renderCard();
  });
  refresh();
});
