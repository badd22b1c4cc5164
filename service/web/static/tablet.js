/* The participant tablet: pair once, wait, answer, and never lose an answer on a flaky network.

An answer sheet lives in local storage from its first tap, with an idempotency key made once per
sheet. Submitting sends it, and keeps re-sending the same sheet with the same key (backing off,
and at once when the network returns) until the service confirms it; only then is it removed.
A reload resumes an unconfirmed sheet. The service stores a key once, so repeats are harmless.

In a two-person trial one tablet serves both people. Whenever the next sheet is for someone else
than the person who last submitted on this tablet, a handover screen asks to pass the tablet on,
naming the next person by the label the experimenter gave them (their code means nothing to
them), and waits for them to tap; every such sheet then says in large type whose it is.
*/
"use strict";

(() => {
  const TOKEN_KEY = "navstudy.tablet.token";
  const SHEET_KEY = "navstudy.tablet.sheet";
  const LAST_KEY = "navstudy.tablet.last"; // the code of whoever last submitted here
  const POLL_MS = 1500;
  const THANKS_MS = 4000;
  const $ = (id) => document.getElementById(id);
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  let mode = "start"; // pair | wait | handover | sheet | sending | thanks
  let sheet = null;
  let handover = null; // the next questionnaire, waiting for its respondent to take the tablet
  let polling = false;

  function show(next) {
    mode = next;
    const screen = next === "sending" ? "sheet" : next;
    for (const name of ["pair", "wait", "handover", "sheet", "thanks"]) {
      $(`${name}-screen`).hidden = name !== screen;
    }
  }

  const token = () => localStorage.getItem(TOKEN_KEY);

  async function call(method, path, body) {
    const headers = { Accept: "application/json", "X-Tablet-Token": token() || "", "X-CSRF-Token": csrf };
    const init = { method, headers, cache: "no-store" };
    if (body !== undefined) {
      headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    const reply = await fetch(path, init); // throws when offline
    let data = null;
    try {
      data = await reply.json();
    } catch (error) {
      data = null;
    }
    return { status: reply.status, data };
  }

  function newKey() {
    // crypto.getRandomValues works on plain http too (randomUUID needs a secure context).
    const bytes = new Uint8Array(16);
    crypto.getRandomValues(bytes);
    return "tab-" + Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  }

  function loadSheet() {
    try {
      return JSON.parse(localStorage.getItem(SHEET_KEY));
    } catch (error) {
      return null;
    }
  }

  const saveSheet = () => localStorage.setItem(SHEET_KEY, JSON.stringify(sheet));

  function unpaired(message) {
    localStorage.removeItem(TOKEN_KEY);
    localStorage.removeItem(LAST_KEY);
    show("pair");
    $("pair-error").textContent = message || "";
    $("pair-error").hidden = !message;
    $("pair-code").focus();
  }

  /* --- pairing ------------------------------------------------------------------------ */

  $("pair-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const code = $("pair-code").value.trim();
    try {
      const reply = await call("POST", "/api/tablet/pair", { code });
      if (reply.status === 200) {
        localStorage.setItem(TOKEN_KEY, reply.data.token);
        $("pair-error").hidden = true;
        show("wait");
        startPolling();
      } else {
        unpaired((reply.data && reply.data.detail) || "That code did not work. Ask the experimenter.");
      }
    } catch (error) {
      unpaired("No connection to the study computer. Check the Wi-Fi, then try again.");
    }
  });

  /* --- waiting for the next questionnaire --------------------------------------------- */

  /* One loop for the page's lifetime; it acts only while waiting, handing over or showing a
     sheet. */
  function startPolling() {
    if (polling) return;
    polling = true;
    poll();
  }

  async function poll() {
    if (mode === "wait" || mode === "handover" || mode === "sheet") {
      try {
        const reply = await call("GET", "/api/tablet/next");
        if (reply.status === 401) {
          polling = false;
          unpaired("This tablet is no longer connected to a session. Enter the new code.");
          return;
        }
        $("wait-note").textContent = "";
        if (reply.status === 200 && reply.data.state === "questionnaire") openSheet(reply.data);
        else if (reply.status === 200 && mode !== "wait") show("wait");
      } catch (error) {
        $("wait-note").textContent = "No network at the moment; the questions will come when it is back.";
      }
    }
    setTimeout(poll, POLL_MS);
  }

  /* --- the answer sheet ----------------------------------------------------------------- */

  const sameSheet = (a, b) => a && b && a.trial_id === b.trial_id && a.participant === b.respondent;

  /* The next questionnaire: resumed, handed over to its respondent, or opened. */
  function openSheet(next) {
    if (mode === "sheet" && sameSheet(sheet, next)) return;
    const stored = loadSheet();
    if (sameSheet(stored, next)) {
      sheet = stored;
    } else {
      const last = localStorage.getItem(LAST_KEY);
      if (last && last !== next.respondent) return showHandover(next, null);
      sheet = newSheet(next, false);
    }
    renderSheet(sheet.view);
    show("sheet");
  }

  function newSheet(next, handedOver) {
    const fresh = {
      trial_id: next.trial_id,
      participant: next.respondent,
      instrument: next.instrument.id,
      items: next.instrument.items.map((i) => i.id),
      view: {
        instrument: next.instrument,
        who: next.two_person || handedOver ? next.respondent_label : null,
        prompt: next.prompt,
      },
      key: newKey(),
      answers: {},
      status: "draft",
    };
    sheet = fresh;
    saveSheet();
    return fresh;
  }

  /* "Please pass the tablet to the other participant", and who that is; ``thanked`` is the
     label of whoever just submitted ("" when they have none), null when nobody just did. */
  function showHandover(next, thanked) {
    if (mode === "handover" && handover && handover.trial_id === next.trial_id && handover.respondent === next.respondent) {
      return;
    }
    handover = next;
    $("handover-check").hidden = $("handover-thanks").hidden = thanked === null;
    $("handover-thanks").textContent = `Thank you${thanked ? `, ${thanked}` : ""}: your answers are saved.`;
    $("handover-name").textContent = next.respondent_label;
    $("handover-ready").textContent = `I am ${next.respondent_label}: show my questions`;
    show("handover");
    $("handover-ready").focus();
  }

  $("handover-ready").addEventListener("click", () => {
    if (mode !== "handover" || !handover) return;
    localStorage.setItem(LAST_KEY, handover.respondent);
    renderSheet(newSheet(handover, true).view);
    handover = null;
    show("sheet");
    window.scrollTo(0, 0);
  });

  function renderSheet(view) {
    $("sheet-who").hidden = !view.who;
    $("sheet-who-name").textContent = view.who || "";
    $("sheet-prompt").textContent = view.prompt || ""; // the service words it (which walk)
    const instrument = view.instrument;
    const template = $("item-template");
    $("items").replaceChildren(
      ...instrument.items.map((item, index) => {
        const node = template.content.firstElementChild.cloneNode(true);
        node.querySelector(".item-number").textContent = `${index + 1}.`;
        node.querySelector(".item-text").textContent = item.text;
        const scale = node.querySelector(".scale");
        for (const point of instrument.scale) {
          const label = document.createElement("label");
          label.className = "option";
          const input = document.createElement("input");
          input.type = "radio";
          input.name = item.id;
          input.value = String(point.value);
          input.checked = sheet.answers[item.id] === point.value;
          input.addEventListener("change", () => {
            sheet.answers[item.id] = point.value;
            saveSheet();
            updateSubmit();
          });
          const number = document.createElement("span");
          number.className = "point";
          number.textContent = point.value;
          const text = document.createElement("span");
          text.className = "point-label";
          text.textContent = point.label;
          label.append(input, number, text);
          scale.append(label);
        }
        return node;
      }),
    );
    $("sheet-status").textContent = "";
    updateSubmit();
  }

  const complete = () => sheet.items.every((id) => sheet.answers[id] !== undefined);

  function updateSubmit() {
    const sending = sheet.status === "sending";
    $("submit").disabled = sending || !complete();
    $("items").querySelectorAll("input").forEach((input) => (input.disabled = sending));
    const missing = sheet.items.length - sheet.items.filter((id) => sheet.answers[id] !== undefined).length;
    $("sheet-hint").textContent = sending
      ? ""
      : missing
        ? `${missing} statement${missing > 1 ? "s" : ""} still to answer.`
        : "All answered. You can change an answer before submitting.";
  }

  $("sheet").addEventListener("submit", (event) => {
    event.preventDefault();
    if (mode !== "sheet" || !complete()) return; // a second tap while sending does nothing
    sheet.status = "sending";
    saveSheet();
    send();
  });

  function waitOrOnline(ms) {
    return new Promise((resolve) => {
      const done = () => {
        clearTimeout(timer);
        window.removeEventListener("online", done);
        resolve();
      };
      const timer = setTimeout(done, ms);
      window.addEventListener("online", done);
    });
  }

  async function send() {
    show("sending");
    updateSubmit();
    $("sheet-status").textContent = "Sending…";
    let delay = 500;
    for (;;) {
      let reply = null;
      try {
        reply = await call("POST", `/api/trials/${sheet.trial_id}/responses`, {
          idempotency_key: sheet.key,
          participant: sheet.participant,
          instrument: sheet.instrument,
          answers: sheet.answers,
        });
      } catch (error) {
        reply = null; // offline: keep the sheet and try again
      }
      if (reply && (reply.status === 200 || reply.status === 201)) return stored();
      if (reply && reply.status === 401) return unpaired("This tablet was disconnected. Enter the new code.");
      if (reply && reply.status === 409 && reply.data && reply.data.response_id) return stored();
      if (reply && reply.status === 409) return closed();
      if (reply && reply.status === 422) return refused(reply.data);
      $("sheet-status").textContent = "Your answers are saved on this tablet and will be sent as soon as the network is back.";
      await waitOrOnline(delay);
      delay = Math.min(delay * 2, 5000);
    }
  }

  /* The sheet is stored: hand the tablet over if the next sheet is someone else's, else thank
     and wait. Offline, the poll finds the next sheet (and hands over) once the network is back. */
  async function stored() {
    const done = sheet;
    localStorage.removeItem(SHEET_KEY);
    localStorage.setItem(LAST_KEY, done.participant);
    sheet = null;
    let next = null;
    try {
      const reply = await call("GET", "/api/tablet/next");
      if (reply.status === 200 && reply.data.state === "questionnaire") next = reply.data;
    } catch (error) {
      next = null;
    }
    if (mode !== "sending") return; // unpaired or reloaded meanwhile
    if (next && next.respondent !== done.participant) return showHandover(next, done.view.who || "");
    show("thanks");
    setTimeout(() => mode === "thanks" && show("wait"), THANKS_MS);
  }

  function closed() {
    localStorage.removeItem(SHEET_KEY);
    sheet = null;
    show("wait");
    $("wait-note").textContent = "The experimenter closed that questionnaire.";
  }

  function refused(data) {
    sheet.status = "draft";
    saveSheet();
    show("sheet");
    updateSubmit();
    const detail = data && Array.isArray(data.detail) ? data.detail.map((d) => d.msg).join("; ") : "";
    $("sheet-status").textContent = `Please check your answers (${detail}) and submit again.`;
  }

  /* --- start ------------------------------------------------------------------------------ */

  // The pairing link carries its code in the fragment (/tablet#code=...), which a browser never
  // sends to the server; it is read once, then cleared from the address bar and the history.
  const linked = new URLSearchParams(window.location.hash.slice(1)).get("code");
  if (window.location.hash) history.replaceState(null, "", window.location.pathname);
  if (linked) $("pair-code").value = linked;
  if (!token()) {
    unpaired("");
    return;
  }
  sheet = loadSheet();
  if (sheet && sheet.status === "sending") {
    renderSheet(sheet.view);
    send();
  } else {
    show("wait");
  }
  startPolling();
})();
