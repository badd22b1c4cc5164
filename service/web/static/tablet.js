/* The participant tablet: pair once, wait, answer every phase's forms, and never lose an answer on
a flaky network.

The service says what comes next (GET /api/tablet/forms/next): the pre-study forms before the
first walk, each per-trial instrument after every walk, the post-study forms after the last, then
"done"; each form in its respondent's language, with the path its answers go to. The tablet's own
words (buttons, hints, the handover) come from TEXT below, in the same language; the instrument's
texts and the sentence naming the walk come worded from the service.

An answer sheet lives in local storage from its first tap, with an idempotency key made once per
sheet; a sheet is one form of one phase, trial, respondent and instrument. Submitting sends it,
and keeps re-sending the same sheet with the same key (backing off, and at once when the network
returns) until the service confirms it; only then is it removed. A reload resumes an unconfirmed
sheet. The service stores a key once, so repeats are harmless.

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
  const LANGUAGE_KEY = "navstudy.tablet.language"; // the last participant's, for idle screens
  const POLL_MS = 1500;
  const THANKS_MS = 4000;

  /* Every word the tablet says itself, per language; a language without a table speaks English. */
  const TEXT = {
    en: {
      pageTitle: "Questionnaire",
      pairTitle: "Connect this tablet",
      pairLead: "Enter the code shown on the experimenter's screen.",
      pairLabel: "Pairing code",
      connect: "Connect",
      pairFailed: "That code did not work. Ask the experimenter.",
      pairOffline: "No connection to the study computer. Check the Wi-Fi, then try again.",
      unpaired: "This tablet is no longer connected to a session. Enter the new code.",
      disconnected: "This tablet was disconnected. Enter the new code.",
      waitTitle: "Thank you for taking part",
      waitLead: "The next questions will appear here after your walk.",
      waitOffline: "No network at the moment; the questions will come when it is back.",
      closed: "The experimenter closed that questionnaire.",
      handoverTitle: "Please pass the tablet to the other participant",
      handoverTo: "These questions are for",
      handoverThanks: (name) => (name ? `Thank you, ${name}: your answers are saved.` : "Thank you: your answers are saved."),
      handoverReady: (name) => `I am ${name}: show my questions`,
      sheetFor: "This sheet is for",
      perTrialTitle: "How did the robot behave?",
      submit: "Submit answers",
      back: "Back",
      next: "Next",
      progress: (n, total) => `${n} of ${total}`,
      missing: (n) => (n === 1 ? "1 question still to answer." : `${n} questions still to answer.`),
      allAnswered: "All answered. You can change an answer before submitting.",
      optional: "(optional)",
      sending: "Sending…",
      savedOffline: "Your answers are saved on this tablet and will be sent as soon as the network is back.",
      refused: (detail) => `Please check your answers (${detail}) and submit again.`,
      thanksTitle: "Thank you!",
      thanksLead: "Your answers are saved. Please hand the tablet back or wait for the next walk.",
      doneTitle: "That was the last question",
      doneLead: "Thank you for taking part! Please hand the tablet back to the experimenter.",
      sliderUnset: "Not answered yet: tap the line or use the arrow keys.",
      sliderValue: (value) => `${value} of 100`,
      rankHint: "Tap the options in the order you prefer them, the one you liked best first.",
      rankChosen: "Your order",
      rankPool: "Still to place",
      condition: (label) => `Condition ${label}`,
      moveUp: (what) => `Move ${what} up`,
      moveDown: (what) => `Move ${what} down`,
      takeOut: (what) => `Take ${what} out of the order`,
      characters: (used, most) => `${used} of ${most} characters`,
    },
    de: {
      pageTitle: "Fragebogen",
      pairTitle: "Dieses Tablet verbinden",
      pairLead: "Geben Sie den Code ein, der auf dem Bildschirm der Versuchsleitung steht.",
      pairLabel: "Verbindungscode",
      connect: "Verbinden",
      pairFailed: "Dieser Code hat nicht funktioniert. Bitte fragen Sie die Versuchsleitung.",
      pairOffline: "Keine Verbindung zum Studienrechner. Prüfen Sie das WLAN und versuchen Sie es erneut.",
      unpaired: "Dieses Tablet ist mit keiner Sitzung mehr verbunden. Geben Sie den neuen Code ein.",
      disconnected: "Die Verbindung dieses Tablets wurde getrennt. Geben Sie den neuen Code ein.",
      waitTitle: "Vielen Dank für Ihre Teilnahme",
      waitLead: "Die nächsten Fragen erscheinen hier nach Ihrem Durchgang.",
      waitOffline: "Gerade gibt es kein Netz; die Fragen kommen, sobald es wieder da ist.",
      closed: "Die Versuchsleitung hat diesen Fragebogen geschlossen.",
      handoverTitle: "Bitte geben Sie das Tablet an die andere Person weiter",
      handoverTo: "Diese Fragen sind für",
      handoverThanks: (name) => (name ? `Danke, ${name}: Ihre Antworten sind gespeichert.` : "Danke: Ihre Antworten sind gespeichert."),
      handoverReady: (name) => `Ich bin ${name}: meine Fragen zeigen`,
      sheetFor: "Dieser Bogen ist für",
      perTrialTitle: "Wie hat sich der Roboter verhalten?",
      submit: "Antworten absenden",
      back: "Zurück",
      next: "Weiter",
      progress: (n, total) => `${n} von ${total}`,
      missing: (n) => (n === 1 ? "Noch 1 Frage zu beantworten." : `Noch ${n} Fragen zu beantworten.`),
      allAnswered: "Alles beantwortet. Vor dem Absenden können Sie jede Antwort noch ändern.",
      optional: "(freiwillig)",
      sending: "Wird gesendet …",
      savedOffline: "Ihre Antworten sind auf diesem Tablet gespeichert und werden gesendet, sobald das Netz wieder da ist.",
      refused: (detail) => `Bitte prüfen Sie Ihre Antworten (${detail}) und senden Sie erneut.`,
      thanksTitle: "Vielen Dank!",
      thanksLead: "Ihre Antworten sind gespeichert. Bitte geben Sie das Tablet zurück oder warten Sie auf den nächsten Durchgang.",
      doneTitle: "Das war die letzte Frage",
      doneLead: "Vielen Dank für Ihre Teilnahme! Bitte geben Sie das Tablet der Versuchsleitung zurück.",
      sliderUnset: "Noch nicht beantwortet: Tippen Sie auf die Linie oder nutzen Sie die Pfeiltasten.",
      sliderValue: (value) => `${value} von 100`,
      rankHint: "Tippen Sie die Möglichkeiten in der Reihenfolge an, die Sie bevorzugen: die beste zuerst.",
      rankChosen: "Ihre Reihenfolge",
      rankPool: "Noch einzuordnen",
      condition: (label) => `Bedingung ${label}`,
      moveUp: (what) => `${what} nach oben`,
      moveDown: (what) => `${what} nach unten`,
      takeOut: (what) => `${what} aus der Reihenfolge nehmen`,
      characters: (used, most) => `${used} von ${most} Zeichen`,
    },
  };

  const $ = (id) => document.getElementById(id);
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const SCREENS = ["pair", "wait", "handover", "sheet", "thanks", "done"];
  let mode = "start"; // pair | wait | handover | sheet | sending | thanks | done
  let sheet = null;
  let handover = null; // the next form, waiting for its respondent to take the tablet
  let polling = false;
  let sends = 0; // sheets sent so far: a poll answered across a send is stale
  let language = "en";

  const t = () => TEXT[language] || TEXT.en;

  /* The tablet's words in ``next`` (a participant's language), on every element that names one. */
  function speak(next) {
    if (!next || next === language) return;
    language = next;
    localStorage.setItem(LANGUAGE_KEY, next);
    applyLanguage();
  }

  function applyLanguage() {
    document.documentElement.lang = language;
    document.title = t().pageTitle;
    document.querySelectorAll("[data-t]").forEach((node) => (node.textContent = t()[node.dataset.t]));
  }

  function show(next) {
    mode = next;
    const screen = next === "sending" ? "sheet" : next;
    for (const name of SCREENS) $(`${name}-screen`).hidden = name !== screen;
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

  /* The sheet kept on this tablet; one without an identity was kept by an older page, which
     could not say which form it answers, and is not resumed. */
  function loadSheet() {
    try {
      const kept = JSON.parse(localStorage.getItem(SHEET_KEY));
      return kept && kept.id ? kept : null;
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
        unpaired((reply.data && reply.data.detail) || t().pairFailed);
      }
    } catch (error) {
      unpaired(t().pairOffline);
    }
  });

  /* --- waiting for the next form ------------------------------------------------------- */

  /* One loop for the page's lifetime; it acts only while waiting, thanking, handing over,
     showing a sheet or done (a walk run again after the last form brings its sheets): not
     while pairing or sending. An answer to a question asked before a sheet was sent is
     dropped: it may still offer that sheet, or say "waiting" over the thanks. */
  function startPolling() {
    if (polling) return;
    polling = true;
    poll();
  }

  async function poll() {
    if (["wait", "thanks", "handover", "sheet", "done"].includes(mode)) {
      const asked = sends;
      try {
        const reply = await call("GET", "/api/tablet/forms/next");
        if (reply.status === 401) {
          polling = false;
          unpaired(t().unpaired);
          return;
        }
        $("wait-note").textContent = "";
        if (reply.status === 200 && asked === sends) showNext(reply.data);
      } catch (error) {
        $("wait-note").textContent = t().waitOffline;
      }
    }
    setTimeout(poll, POLL_MS);
  }

  /* What the service said comes next: a form (at once, even over the thanks), ``waiting``
     (after the thanks have been read) or ``done``. */
  function showNext(next) {
    speak(next.language);
    if (next.state === "form") openSheet(next);
    else if (next.state === "done" && mode !== "done") show("done");
    else if (next.state === "waiting" && mode !== "wait" && mode !== "thanks") show("wait");
  }

  /* --- the answer sheet ----------------------------------------------------------------- */

  /* A sheet is one form of one phase, trial, respondent and instrument. */
  const identity = (form) => [form.phase, form.trial_id, form.respondent, form.instrument.id].join("|");
  const sameSheet = (stored, next) => Boolean(stored && next && stored.id === identity(next));

  /* The next form: resumed, handed over to its respondent, or opened. */
  function openSheet(next) {
    if (mode === "sheet" && sameSheet(sheet, next)) return;
    const stored = loadSheet();
    if (sameSheet(stored, next)) {
      sheet = stored;
    } else {
      const last = localStorage.getItem(LAST_KEY);
      if (last && last !== next.respondent) return showHandover(next, null);
      newSheet(next, false);
    }
    renderSheet();
    show("sheet");
  }

  function newSheet(next, handedOver) {
    sheet = {
      id: identity(next),
      phase: next.phase,
      respondent: next.respondent,
      instrument: next.instrument.id,
      submit_path: next.submit_path,
      view: {
        instrument: next.instrument,
        conditions: next.conditions,
        oneItem: next.one_item_at_a_time,
        perTrial: next.phase === "per_trial",
        who: next.two_person || handedOver ? next.respondent_label : null,
        prompt: next.prompt,
      },
      key: newKey(),
      answers: {},
      index: 0,
      status: "draft",
    };
    saveSheet();
  }

  /* "Please pass the tablet to the other participant", and who that is; ``thanked`` is the
     label of whoever just submitted ("" when they have none), null when nobody just did. */
  function showHandover(next, thanked) {
    if (mode === "handover" && handover && identity(handover) === identity(next)) return;
    handover = next;
    $("handover-check").hidden = $("handover-thanks").hidden = thanked === null;
    $("handover-thanks").textContent = t().handoverThanks(thanked);
    $("handover-name").textContent = next.respondent_label;
    $("handover-ready").textContent = t().handoverReady(next.respondent_label);
    show("handover");
    $("handover-ready").focus();
  }

  $("handover-ready").addEventListener("click", () => {
    if (mode !== "handover" || !handover) return;
    localStorage.setItem(LAST_KEY, handover.respondent);
    newSheet(handover, true);
    handover = null;
    renderSheet();
    show("sheet");
    window.scrollTo(0, 0);
  });

  /* --- the items, one renderer per kind ------------------------------------------------- */

  const items = () => sheet.view.instrument.items;

  /* Whether ``value`` answers ``item``: a ranking only once every label has its place, a
     multiple choice once something is chosen, a text once it holds more than spaces. */
  function answers(item, value) {
    if (value === undefined || value === null) return false;
    if (item.kind === "ranking") return value.length === sheet.view.conditions.length;
    if (item.kind === "multiple_choice") return value.length > 0;
    if (item.kind === "free_text") return value.trim() !== "";
    return true;
  }

  const answered = (item) => answers(item, sheet.answers[item.id]);

  function setAnswer(item, value) {
    if (value === undefined) delete sheet.answers[item.id];
    else sheet.answers[item.id] = value;
    saveSheet();
    updateSubmit();
  }

  function element(tag, className, text) {
    const node = document.createElement(tag);
    if (className) node.className = className;
    if (text !== undefined) node.textContent = text;
    return node;
  }

  /* Radios named after the item, one per value, each showing ``point`` and maybe ``label``. */
  function radios(item, values, caption) {
    const box = element("div", "scale");
    box.style.setProperty("--points", String(values.length));
    for (const value of values) {
      const option = element("label", "option");
      const input = element("input");
      input.type = "radio";
      input.name = item.id;
      input.value = String(value);
      input.checked = sheet.answers[item.id] === value;
      input.addEventListener("change", () => setAnswer(item, value));
      option.append(input, ...caption(value));
      box.append(option);
    }
    return box;
  }

  function ratingPoints() {
    const scale = sheet.view.instrument.scale;
    const points = [];
    for (let value = scale.min; value <= scale.max; value += 1) points.push(value);
    return points;
  }

  function likert(item) {
    const labels = sheet.view.instrument.scale.labels || {};
    return radios(item, ratingPoints(), (value) => {
      const parts = [element("span", "point", String(value))];
      if (labels[String(value)]) parts.push(element("span", "point-label", labels[String(value)]));
      return parts;
    });
  }

  /* Two opposite words with the scale's points between them. */
  function differential(item) {
    const row = element("div", "differential");
    const scale = radios(item, ratingPoints(), (value) => [element("span", "point", String(value))]);
    row.append(element("span", "anchor anchor-low", item.anchors.low), scale, element("span", "anchor anchor-high", item.anchors.high));
    return row;
  }

  /* A 0-100 slider that counts as answered only once the participant set it: until then its
     thumb is hidden and it says so, since a thumb resting at 50 would read as an answer. */
  function slider(item, legendId) {
    const box = element("div", "vas");
    const input = element("input");
    input.type = "range";
    input.min = "0";
    input.max = "100";
    input.step = "1";
    input.setAttribute("aria-labelledby", legendId);
    const shown = element("output", "vas-value");
    const line = element("div", "vas-line");
    line.append(element("span", "anchor anchor-low", item.anchors.low), input, element("span", "anchor anchor-high", item.anchors.high));
    const reflect = () => {
      const value = sheet.answers[item.id];
      box.classList.toggle("unset", value === undefined);
      input.value = String(value === undefined ? 50 : value);
      const words = value === undefined ? t().sliderUnset : t().sliderValue(value);
      input.setAttribute("aria-valuetext", words);
      shown.textContent = words;
    };
    const set = () => {
      setAnswer(item, Number(input.value));
      reflect();
    };
    input.addEventListener("input", set);
    input.addEventListener("change", set);
    input.addEventListener("pointerup", set); // a tap on the thumb's resting place sets it too
    reflect();
    box.append(line, shown);
    return box;
  }

  function choices(item, type) {
    const list = element("div", "choices");
    for (const option of item.options) {
      const row = element("label", "choice");
      const input = element("input");
      input.type = type;
      input.name = item.id;
      input.value = option.code;
      const chosen = sheet.answers[item.id];
      input.checked = type === "radio" ? chosen === option.code : Boolean(chosen && chosen.includes(option.code));
      input.addEventListener("change", () => {
        if (type === "radio") return setAnswer(item, option.code);
        const codes = [...list.querySelectorAll("input:checked")].map((box) => box.value);
        setAnswer(item, codes.length ? codes : undefined);
      });
      row.append(input, element("span", "choice-label", option.label));
      list.append(row);
    }
    return list;
  }

  function freeText(item, legendId) {
    const box = element("div", "free-text");
    const area = element("textarea");
    area.name = item.id;
    area.rows = 4;
    area.maxLength = item.max_length;
    area.setAttribute("aria-labelledby", legendId);
    area.value = sheet.answers[item.id] || "";
    const count = element("p", "note count");
    const counted = () => (count.textContent = t().characters(area.value.length, item.max_length));
    area.addEventListener("input", () => {
      setAnswer(item, area.value === "" ? undefined : area.value);
      counted();
    });
    counted();
    box.append(area, count);
    return box;
  }

  /* The blinded labels in the participant's order: tap one still to place to put it next, move
     a placed one with its up/down buttons or take it out again; every control is a button, so a
     keyboard orders as well as a finger. */
  function ranking(item) {
    const box = element("div", "ranking");
    const draw = (focusOn) => {
      const order = sheet.answers[item.id] || [];
      const name = (label) => t().condition(label);
      const chosen = element("ol", "ranked");
      chosen.setAttribute("aria-label", t().rankChosen);
      order.forEach((label, place) => {
        const row = element("li", "ranked-item");
        row.dataset.label = label;
        const move = (to) => {
          const next = [...order];
          [next[place], next[to]] = [next[to], next[place]];
          update(next, `[data-label="${label}"] .${to < place ? "up" : "down"}`);
        };
        const up = button("up", "↑", t().moveUp(name(label)), () => move(place - 1), place === 0);
        const down = button("down", "↓", t().moveDown(name(label)), () => move(place + 1), place === order.length - 1);
        const out = button("out", "×", t().takeOut(name(label)), () => update(order.filter((l) => l !== label), ".pool button"), false);
        row.append(element("span", "rank-number", `${place + 1}.`), element("span", "rank-label", name(label)), up, down, out);
        chosen.append(row);
      });
      const pool = element("div", "pool");
      pool.setAttribute("role", "group");
      pool.setAttribute("aria-label", t().rankPool);
      for (const label of sheet.view.conditions.filter((l) => !order.includes(l))) {
        pool.append(button("place", name(label), null, () => update([...order, label], ".pool button"), false));
      }
      box.replaceChildren(element("p", "note", t().rankHint), chosen, pool);
      const focus = focusOn && (box.querySelector(focusOn) || box.querySelector("button:not(:disabled)"));
      if (focus) focus.focus();
    };
    const update = (order, focusOn) => {
      setAnswer(item, order.length ? order : undefined);
      draw(focusOn);
    };
    draw(null);
    return box;
  }

  function button(className, text, label, action, disabled) {
    const node = element("button", className, text);
    node.type = "button";
    if (label) node.setAttribute("aria-label", label);
    node.disabled = disabled;
    node.addEventListener("click", action);
    return node;
  }

  const RENDERERS = {
    likert,
    semantic_differential: differential,
    visual_analogue: slider,
    single_choice: (item) => choices(item, "radio"),
    multiple_choice: (item) => choices(item, "checkbox"),
    free_text: freeText,
    ranking,
  };

  function renderItem(item, index) {
    const node = $("item-template").content.firstElementChild.cloneNode(true);
    const legendId = `item-${index}-legend`;
    node.dataset.item = item.id;
    node.querySelector("legend").id = legendId;
    node.querySelector(".item-number").textContent = `${index + 1}.`;
    const text = node.querySelector(".item-text");
    if (item.text) text.textContent = item.text;
    else {
      text.textContent = `${item.anchors.low} – ${item.anchors.high}`; // a differential's pair
      text.classList.add("sr-only");
    }
    node.querySelector(".item-optional").textContent = item.required ? "" : t().optional;
    node.append(RENDERERS[item.kind](item, legendId));
    return node;
  }

  function renderSheet() {
    const view = sheet.view;
    $("sheet-who").hidden = !view.who;
    $("sheet-who-name").textContent = view.who || "";
    $("sheet-title").textContent = view.perTrial ? t().perTrialTitle : view.instrument.title;
    $("sheet-prompt").textContent = view.prompt || ""; // the service words it (which walk)
    $("sheet-instructions").textContent = view.instrument.instructions || "";
    $("items").replaceChildren(...items().map(renderItem));
    $("sheet-status").textContent = "";
    updateSubmit();
  }

  /* --- one item at a time ---------------------------------------------------------------- */

  function step(by) {
    sheet.index = Math.min(Math.max(sheet.index + by, 0), items().length - 1);
    saveSheet();
    updateSubmit();
    const shown = $("items").children[sheet.index];
    const first = shown.querySelector("input, textarea, button:not(:disabled)");
    (first || shown).focus();
  }

  $("back").addEventListener("click", () => step(-1));
  $("next").addEventListener("click", () => step(1));

  /* Which items show, and the progress and buttons that go with them. */
  function layOut() {
    const oneItem = sheet.view.oneItem;
    const last = sheet.index === items().length - 1;
    [...$("items").children].forEach((node, index) => (node.hidden = oneItem && index !== sheet.index));
    $("one-item-nav").hidden = !oneItem;
    $("sheet-progress").hidden = !oneItem;
    $("sheet-progress").textContent = oneItem ? t().progress(sheet.index + 1, items().length) : "";
    $("back").disabled = sheet.index === 0;
    const current = items()[sheet.index];
    $("next").hidden = last;
    $("next").disabled = current.required && !answered(current);
    $("submit").hidden = oneItem && !last;
  }

  /* --- submitting ------------------------------------------------------------------------- */

  const complete = () => items().every((item) => !item.required || answered(item));

  /* While a sheet is being sent nothing on it changes: every control is disabled. */
  function updateSubmit() {
    const sending = sheet.status === "sending";
    layOut();
    $("submit").disabled = sending || !complete();
    if (sending) {
      $("back").disabled = $("next").disabled = true;
      $("items").querySelectorAll("input, textarea, button").forEach((control) => (control.disabled = true));
    }
    const missing = items().filter((item) => item.required && !answered(item)).length;
    $("sheet-hint").textContent = sending ? "" : missing ? t().missing(missing) : t().allAnswered;
  }

  /* What is sent: the answered items only (an optional item left blank is left out). */
  function payload() {
    const given = {};
    for (const item of items()) if (answered(item)) given[item.id] = sheet.answers[item.id];
    const body = { idempotency_key: sheet.key, instrument: sheet.instrument, answers: given };
    if (sheet.phase === "per_trial") body.participant = sheet.respondent;
    else body.phase = sheet.phase;
    return body;
  }

  $("sheet").addEventListener("submit", (event) => {
    event.preventDefault();
    if (mode !== "sheet" || !complete()) return; // a second tap while sending does nothing
    sheet.status = "sending";
    sheet.body = payload(); // fixed once: every retry sends exactly the same sheet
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
    sends += 1;
    show("sending");
    updateSubmit();
    $("sheet-status").textContent = t().sending;
    let delay = 500;
    for (;;) {
      let reply = null;
      try {
        reply = await call("POST", sheet.submit_path, sheet.body);
      } catch (error) {
        reply = null; // offline: keep the sheet and try again
      }
      if (reply && (reply.status === 200 || reply.status === 201)) return stored();
      if (reply && reply.status === 401) return unpaired(t().disconnected);
      if (reply && reply.status === 409 && reply.data && reply.data.response_id) return stored();
      if (reply && reply.status === 409) return closed();
      if (reply && reply.status === 422) return refused(reply.data);
      $("sheet-status").textContent = t().savedOffline;
      await waitOrOnline(delay);
      delay = Math.min(delay * 2, 5000);
    }
  }

  /* The sheet is stored: the respondent's next form opens at once, someone else's asks for the
     tablet to be handed over, and nothing more to answer thanks and waits (or says it is all
     done). Offline, the poll finds the next form (and hands over) once the network is back. */
  async function stored() {
    const done = sheet;
    localStorage.removeItem(SHEET_KEY);
    localStorage.setItem(LAST_KEY, done.respondent);
    sheet = null;
    let next = null;
    try {
      const reply = await call("GET", "/api/tablet/forms/next");
      if (reply.status === 200) next = reply.data;
    } catch (error) {
      next = null;
    }
    if (mode !== "sending") return; // unpaired or reloaded meanwhile
    if (next) speak(next.language);
    if (next && next.state === "form" && next.respondent !== done.respondent) return showHandover(next, done.view.who || "");
    if (next && next.state === "form") {
      show("wait"); // openSheet opens it from any screen but the sheet it replaces
      openSheet(next);
      return window.scrollTo(0, 0);
    }
    if (next && next.state === "done") return show("done");
    show("thanks");
    setTimeout(() => mode === "thanks" && show("wait"), THANKS_MS);
  }

  function closed() {
    localStorage.removeItem(SHEET_KEY);
    sheet = null;
    show("wait");
    $("wait-note").textContent = t().closed;
  }

  function refused(data) {
    sheet.status = "draft";
    delete sheet.body;
    saveSheet();
    show("sheet");
    renderSheet();
    const detail = data && Array.isArray(data.detail) ? data.detail.map((d) => d.msg).join("; ") : "";
    $("sheet-status").textContent = t().refused(detail);
  }

  /* --- start ------------------------------------------------------------------------------ */

  const browserLanguage = (navigator.language || "en").slice(0, 2);
  language = localStorage.getItem(LANGUAGE_KEY) || (TEXT[browserLanguage] ? browserLanguage : "en");
  applyLanguage();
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
    renderSheet();
    send();
  } else {
    show("wait");
  }
  startPolling();
})();
