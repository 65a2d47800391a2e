(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("dtapp-data").textContent);
  var gd = null, now = data.t0, playing = false, lastWall = null, zoneOn = [];
  var slider = null, label = null, button = null, rate = null, faces = null;

  function locate(u, t) {
    var ts = u.t, n = ts.length;
    if (!(n > 1 && t >= ts[0] && t < ts[n - 1])) return null;
    var lo = 0, hi = n - 1;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (ts[mid] <= t) lo = mid; else hi = mid;
    }
    var span = ts[hi] - ts[lo], s = (t - ts[lo]) / span, p = u.p, a = 3 * lo, b = a + 3;
    var dx = p[b] - p[a], dy = p[b + 1] - p[a + 1], dz = p[b + 2] - p[a + 2];
    return [p[a] + s * dx, p[a + 1] + s * dy, p[a + 2] + s * dz,
            Math.sqrt(dx * dx + dy * dy + dz * dz) / span];
  }

  function drawUavs(t) {
    if (data.traces.spheres === null) return;
    var uavs = data.uavs, n = uavs.length, sp = data.sphere, nv = sp.x.length;
    var nf = sp.f.length / 3, i, v;
    var cx = new Array(n), cy = new Array(n), cz = new Array(n), text = new Array(n);
    var where = [];
    for (i = 0; i < n; i++) {
      var u = uavs[i], at = locate(u, t);
      if (at === null) {
        cx[i] = cy[i] = cz[i] = null;
        text[i] = "";
        continue;
      }
      where.push(i, at);
      cx[i] = at[0]; cy[i] = at[1]; cz[i] = at[2];
      text[i] = u.h + "<br>t = " + t.toFixed(2) + " s<br>speed " + at[3].toFixed(2) +
        " m/s (cruise " + u.v + ")<br>radius " + u.r + " m<br>take-off delay " + u.d + " s";
    }
    // only UAVs in the airspace get a sphere; with none, one empty triangle keeps the trace
    var m = where.length / 2, count = Math.max(m * nv, 3), tris = Math.max(m * nf, 1);
    var sx = new Float32Array(count), sy = new Float32Array(count), sz = new Float32Array(count);
    var colours = new Array(count).fill("#000000");
    for (var s = 0; s < m; s++) {
      var w = uavs[where[2 * s]], c = where[2 * s + 1], base = s * nv;
      for (v = 0; v < nv; v++) {
        sx[base + v] = c[0] + w.r * sp.x[v];
        sy[base + v] = c[1] + w.r * sp.y[v];
        sz[base + v] = c[2] + w.r * sp.z[v];
        colours[base + v] = w.c;
      }
    }
    if (m === 0) {
      sx.fill(uavs[0].p[0]); sy.fill(uavs[0].p[1]); sz.fill(uavs[0].p[2]);
    }
    Plotly.restyle(gd, {
      x: [sx, cx], y: [sy, cy], z: [sz, cz], hovertext: ["", text],
      i: [faces.i.subarray(0, tris), undefined], j: [faces.j.subarray(0, tris), undefined],
      k: [faces.k.subarray(0, tris), undefined], vertexcolor: [colours, undefined]
    }, [data.traces.spheres, data.traces.centres]);
  }

  function sphereFaces() {
    // the triangles of every UAV's sphere, in one array per corner; a frame uses a prefix
    var sp = data.sphere, nv = sp.x.length, nf = sp.f.length / 3, n = data.uavs.length;
    var out = {i: new Int32Array(n * nf), j: new Int32Array(n * nf), k: new Int32Array(n * nf)};
    for (var u = 0; u < n; u++) {
      for (var q = 0; q < nf; q++) {
        out.i[u * nf + q] = sp.f[3 * q] + u * nv;
        out.j[u * nf + q] = sp.f[3 * q + 1] + u * nv;
        out.k[u * nf + q] = sp.f[3 * q + 2] + u * nv;
      }
    }
    return out;
  }

  function drawZones(t) {
    var zones = data.zones, changed = false, opacity = [];
    for (var j = 0; j < zones.length; j++) {
      var on = t >= zones[j].t0 && t <= zones[j].t1;
      if (zoneOn[j] !== on) changed = true;
      zoneOn[j] = on;
      opacity.push(data.zoneOpacity[on ? 1 : 0]);
    }
    if (changed) Plotly.restyle(gd, {opacity: opacity}, data.traces.zones);
  }

  function setTime(t) {
    now = Math.min(Math.max(Number(t), data.t0), data.t1);
    slider.value = String(now);
    label.textContent = "t = " + now.toFixed(2) + " s";
    drawZones(now);
    drawUavs(now);
    return now;
  }

  function step(wall) {
    if (!playing) return;
    if (lastWall !== null) {
      var t = now + (wall - lastWall) / 1000 * Number(rate.value);
      if (t >= data.t1) { setTime(data.t1); pause(); return; }
      setTime(t);
    }
    lastWall = wall;
    window.requestAnimationFrame(step);
  }

  function play() {
    if (playing) return;
    if (now >= data.t1) setTime(data.t0);
    playing = true; lastWall = null; button.textContent = "Pause";
    window.requestAnimationFrame(step);
  }

  function pause() { playing = false; button.textContent = "Play"; }

  function start(plotId) {
    gd = document.getElementById(plotId);
    faces = sphereFaces();
    slider = document.getElementById("dtapp-time");
    label = document.getElementById("dtapp-time-label");
    button = document.getElementById("dtapp-play");
    rate = document.getElementById("dtapp-rate");
    slider.addEventListener("input", function () { pause(); setTime(slider.value); });
    button.addEventListener("click", function () { if (playing) pause(); else play(); });
    var marks = document.querySelectorAll("li.mark[data-t]");
    for (var m = 0; m < marks.length; m++) {
      marks[m].addEventListener("click", function (e) {
        pause(); setTime(e.currentTarget.getAttribute("data-t"));
      });
    }
    Plotly.Plots.resize(gd);  // the panel beside the plot did not exist when it was sized
    setTime(data.t0);
    window.dtappViewer = {setTime: setTime, time: function () { return now; },
                          play: play, pause: pause, data: data};
  }

  window.dtappViewerStart = function (plotId) {
    // plotly's own script runs inside the page body, before the controls below it exist
    if (document.readyState === "loading") {
      document.addEventListener("DOMContentLoaded", function () { start(plotId); });
    } else {
      start(plotId);
    }
  };
})();
