// Test-only lcm-spy plugin (tests/integration/spy_test.cpp). lcm-spy 1.3.1 instantiates every
// lcm.spy.SpyPlugin it finds on the class path at start-up; this one does nothing unless
// TROCAR_SPY_PROBE_OUT is set. Then, every 0.5 s, it writes what lcm-spy's windows show to that
// file (written whole, then renamed into place):
//   frame <x> <y> <width> <height> <title>          for every visible window
//   columns <name>\t<name>...                        the channel table's column names
//   row <cell>\t<cell>...                            one line per channel, as displayed
// Once the file <TROCAR_SPY_PROBE_OUT>.open exists, it double-clicks the row of the channel named
// in it, once (lcm-spy opens its viewer of the decoded message), and places the viewer beside the
// main window, so a screenshot shows both.
import java.awt.Component;
import java.awt.Container;
import java.awt.Frame;
import java.awt.Rectangle;
import java.awt.event.MouseEvent;
import java.nio.charset.StandardCharsets;
import java.nio.file.Files;
import java.nio.file.Path;
import java.nio.file.Paths;
import java.nio.file.StandardCopyOption;
import javax.swing.Action;
import javax.swing.JDesktopPane;
import javax.swing.JTable;
import javax.swing.SwingUtilities;
import javax.swing.table.TableModel;
import lcm.spy.ChannelData;
import lcm.spy.SpyPlugin;

public class TrocarSpyProbe implements SpyPlugin {
  private static final long PERIOD_MS = 500;
  private boolean opened = false;

  public TrocarSpyProbe() {
    final String out = System.getenv("TROCAR_SPY_PROBE_OUT");
    if (out == null || out.isEmpty()) return;
    Thread thread = new Thread(() -> {
      while (true) {
        try {
          Thread.sleep(PERIOD_MS);
          dump(Paths.get(out), requested(Paths.get(out + ".open")));
        } catch (InterruptedException e) {
          return;
        } catch (Exception e) {
          System.err.println("TrocarSpyProbe: " + e);
        }
      }
    }, "trocar-spy-probe");
    thread.setDaemon(true);
    thread.start();
  }

  @Override
  public boolean canHandle(long fingerprint) {
    return false;
  }

  @Override
  public Action getAction(JDesktopPane desktop, ChannelData channel) {
    return null;
  }

  private static String requested(Path trigger) {
    try {
      return Files.exists(trigger) ? new String(Files.readAllBytes(trigger), StandardCharsets.UTF_8).trim() : null;
    } catch (Exception e) {
      return null;
    }
  }

  private void dump(Path out, String open) throws Exception {
    final StringBuilder text = new StringBuilder();
    SwingUtilities.invokeAndWait(() -> {
      JTable table = null;
      Frame main = null;
      for (Frame frame : Frame.getFrames()) {
        if (!frame.isVisible()) continue;
        JTable found = findTable(frame);
        if (found != null && table == null) {
          table = found;
          main = frame;
        }
      }
      if (opened && main != null) {
        for (Frame frame : Frame.getFrames()) {
          if (frame.isVisible() && frame != main && frame.getX() < main.getWidth()) {
            frame.setLocation(main.getX() + main.getWidth() + 5, main.getY());
          }
        }
      }
      for (Frame frame : Frame.getFrames()) {
        if (!frame.isVisible()) continue;
        Rectangle b = frame.getBounds();
        text.append("frame ").append(b.x).append(' ').append(b.y).append(' ').append(b.width).append(' ')
            .append(b.height).append(' ').append(frame.getTitle()).append('\n');
      }
      if (table == null) return;
      TableModel model = table.getModel();
      text.append("columns");
      for (int c = 0; c < model.getColumnCount(); ++c) text.append(c == 0 ? " " : "\t").append(model.getColumnName(c));
      text.append('\n');
      for (int r = 0; r < model.getRowCount(); ++r) {
        text.append("row");
        for (int c = 0; c < model.getColumnCount(); ++c) {
          Object v = model.getValueAt(r, c);
          text.append(c == 0 ? " " : "\t").append(v == null ? "" : v.toString().trim());
        }
        text.append('\n');
        if (!opened && open != null && open.equals(String.valueOf(model.getValueAt(r, 0)))) {
          opened = true;
          int viewRow = table.convertRowIndexToView(r);
          Rectangle cell = table.getCellRect(viewRow, 0, true);
          table.setRowSelectionInterval(viewRow, viewRow);
          int x = cell.x + cell.width / 2, y = cell.y + cell.height / 2;
          long now = System.currentTimeMillis();
          for (int id : new int[] {MouseEvent.MOUSE_PRESSED, MouseEvent.MOUSE_RELEASED, MouseEvent.MOUSE_CLICKED}) {
            table.dispatchEvent(new MouseEvent(table, id, now, 0, x, y, 2, false, MouseEvent.BUTTON1));
          }
        }
      }
    });
    Path tmp = Paths.get(out.toString() + ".tmp");
    Files.write(tmp, text.toString().getBytes(StandardCharsets.UTF_8));
    Files.move(tmp, out, StandardCopyOption.REPLACE_EXISTING, StandardCopyOption.ATOMIC_MOVE);
  }

  private static JTable findTable(Component component) {
    if (component instanceof JTable) return (JTable) component;
    if (component instanceof Container) {
      for (Component child : ((Container) component).getComponents()) {
        JTable t = findTable(child);
        if (t != null) return t;
      }
    }
    return null;
  }
}
