"""Placed cursors on the report's plotly figures: the JavaScript of `rigCursors(div)`.

A click on a point places cursor A, the next click B, the next A again: a dashed vertical line at
the point's x on its axis, and above the figure each cursor's reading (x and y with the axes'
titles as units, and the curve's name) and B - A when both share their axes' units. A
double-click (plotly's reset of the zoom) clears them. The figure's own shapes and annotations
(coherence shading, the threshold) are kept. `analysis.report` inlines the script once in the
page's head and calls `rigCursors` on each figure after plotly has drawn it; `gd.rigPlace(x, y,
xaxis, yaxis, name)` places a cursor as a click would (the tests call it in headless Chromium).
"""

__all__ = ["CURSORS_JS"]

CURSORS_JS = r"""
function rigCursors(gd) {
  /* Placed cursors: a click on a point sets cursor A, the next B, then A again; each is a dashed
     vertical line at the point's x (on its axis) with its reading, B - A read above the figure;
     a double-click (plotly's reset of the zoom) clears them. The figure's own shapes stay. */
  var base = null, marks = [];
  function unit(axis) {  /* the unit in an axis title's last parentheses, else the title */
    var given = (axis && gd.layout[axis._name]) || {}, title = given.title || '';
    title = typeof title === 'string' ? title : (title.text || '');
    var found = /\(([^()]*)\)\s*$/.exec(title);
    return found ? found[1] : title;
  }
  function xunit(axis) {  /* shared frequency axes: the title sits on the bottom row only */
    var layout = gd._fullLayout, own = unit(axis);
    if (own) { return own; }
    var keys = Object.keys(layout).filter(function (k) { return /^xaxis[0-9]*$/.test(k); });
    for (var i = 0; i < keys.length; i++) {
      var other = layout[keys[i]];
      var linked = other.matches === axis._id || axis.matches === other._id
                   || (axis.matches && other.matches === axis.matches);
      if (linked && unit(other)) { return unit(other); }
    }
    return '';
  }
  function text(m) {
    return m.name + ': ' + m.x.toPrecision(5) + ' ' + m.xu + ', ' + m.y.toPrecision(5) + ' '
           + m.yu + (m.trace ? ' (' + m.trace + ')' : '');
  }
  function draw() {
    if (base === null) { base = {shapes: (gd.layout.shapes || []).slice(),
                                 annotations: (gd.layout.annotations || []).slice()}; }
    var shapes = base.shapes.slice(), lines = [];
    marks.forEach(function (m) {
      shapes.push({type: 'line', xref: m.xref, yref: 'paper', x0: m.x, x1: m.x, y0: 0, y1: 1,
                   line: {color: '#000', width: 1, dash: 'dash'}, name: 'rig-cursor'});
      lines.push(text(m));
    });
    if (marks.length === 2 && marks[0].xu === marks[1].xu && marks[0].yu === marks[1].yu) {
      lines.push('B - A: ' + (marks[1].x - marks[0].x).toPrecision(4) + ' ' + marks[0].xu + ', '
                 + (marks[1].y - marks[0].y).toPrecision(4) + ' ' + marks[0].yu);
    }
    var notes = base.annotations.slice();
    if (lines.length) {
      notes.push({xref: 'paper', yref: 'paper', x: 0, y: 1, yshift: 6, xanchor: 'left',
                  yanchor: 'bottom', align: 'left', showarrow: false, text: lines.join('<br>'),
                  bgcolor: 'rgba(255,255,255,0.9)', bordercolor: '#000', borderwidth: 1,
                  font: {size: 11}, name: 'rig-cursor-readout'});
    }
    Plotly.relayout(gd, {shapes: shapes, annotations: notes});
  }
  gd.rigPlace = function (x, y, xaxis, yaxis, trace) {
    var name = marks.length === 2 ? (marks[1].name === 'A' ? 'B' : 'A')
                                  : (marks.length === 1 ? 'B' : 'A');
    if (marks.length === 2) { marks = marks.filter(function (m) { return m.name !== name; }); }
    marks.push({name: name, x: x, y: y, xref: xaxis._id, xu: xunit(xaxis), yu: unit(yaxis),
                trace: trace});
    marks.sort(function (a, b) { return a.name < b.name ? -1 : 1; });
    draw();
  };
  gd.on('plotly_click', function (event) {
    var p = event.points[0];
    if (typeof p.x === 'number' && typeof p.y === 'number') {
      gd.rigPlace(p.x, p.y, p.xaxis, p.yaxis, p.data.name || '');
    }
  });
  gd.on('plotly_doubleclick', function () { if (marks.length) { marks = []; draw(); } });
}
"""
